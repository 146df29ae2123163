// Minimal C++ use of mpic: the paper's 6-D impedance, the Δu box, one update.
#include <mpic/mpic.hpp>

#include <cstdio>

int main() {
  Eigen::VectorXd M(6), D(6), K(6);
  M << 5, 5, 5, 2, 2, 2;                      // [kg], [kg m²]
  D << 77.5, 77.5, 31.6, 63.2, 63.2, 63.2;    // [N s/m]
  K << 300, 300, 50, 500, 500, 500;           // [N/m]
  const mpic::Impedance imp = mpic::Impedance::diagonal(M, D, K);

  mpic::Limits limits(6);
  limits.delta_u_min.setConstant(-0.1);       // [m/s²] per step
  limits.delta_u_max.setConstant(0.1);
  limits.position_min[0] = -0.006;            // [m]

  mpic::MpicSettings settings;
  settings.dt = 0.002;                        // [s]
  settings.horizon = 5;
  mpic::MPIC ctrl(imp, limits, settings);     // allocates and factorizes once
  mpic::ImpedanceController ic(imp);

  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  in.x0[6] = -0.004;                          // p_x [m]
  Eigen::VectorXd xr = Eigen::VectorXd::Zero(18), ur = Eigen::VectorXd::Zero(6);
  xr[6] = -0.01;                              // reference beyond the bound
  in.set_constant_reference(xr, ur);

  const mpic::Status st = ctrl.update(in, out);  // allocation free
  Eigen::VectorXd u_ic(6);
  ic.update(in.x0, xr, ur, u_ic);
  std::printf("status=%s u_x=%.6f (IC %.6f) iterations=%d solve_time=%.1f us\n", mpic::to_string(st), out.u[0],
              u_ic[0], out.iterations, out.solve_time * 1e6);
  return (st == mpic::Status::kOptimal || st == mpic::Status::kSoftConstraintsRelaxed) ? 0 : 1;
}
