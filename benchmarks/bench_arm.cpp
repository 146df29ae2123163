// The arm controller's step in a closed loop, in C++ (mpic::arm):
//
//   mpic_bench_arm MODEL.xml|urdf EE_FRAME [--steps N] [--horizon H] [--dt S] [--ic]
//
// Plant: the same rigid-body model integrated with Pinocchio's ABA (semi-implicit Euler,
// 4 substeps per control period) — independent of the controller's own code path. The
// reference is a 5 cm circle in x–y through the start pose, 2 s per turn (157 mm/s), under the
// paper's constraints (Δu box ±0.1, p_x ≥ −6 mm from the start, v_x, v_y ≤ 20 mm/s, a_y ≥ −0.4),
// so the bounds are active most of the time. Prints median, p99 and max of ArmOutput::step_time
// and of the dynamics terms alone (Pinocchio), in µs.
#include <mpic/arm/arm_controller.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/parsers/mjcf.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

struct Stats {
  double median, p99, max;
};

Stats stats(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const auto at = [&](double q) { return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1)))]; };
  return {at(0.5) * 1e6, at(0.99) * 1e6, v.back() * 1e6};
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MODEL EE_FRAME [--steps N] [--horizon H] [--dt S] [--ic]\n", argv[0]);
    return 2;
  }
  const std::string path = argv[1], ee = argv[2];
  int steps = 20000, H = 5;
  double dt = 0.002;
  bool ic = false;
  for (int i = 3; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--steps") && i + 1 < argc) steps = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--horizon") && i + 1 < argc) H = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--dt") && i + 1 < argc) dt = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--ic")) ic = true;
  }
  mpic::ArmModel arm(path, ee);
  const int n = arm.dof();
  // the plant: the same file, read by Pinocchio directly
  pinocchio::Model pm;
  if (path.size() > 5 && path.substr(path.size() - 5) == ".urdf")
    pinocchio::urdf::buildModel(path, pm);
  else
    pinocchio::mjcf::buildModel(path, pm);
  pinocchio::Data pd(pm);

  Eigen::VectorXd M(6), D(6), K(6);
  M << 5, 5, 5, 2, 2, 2;
  D << 77.5, 77.5, 31.6, 63.2, 63.2, 63.2;
  K << 300, 300, 50, 500, 500, 500;
  const mpic::Impedance imp = mpic::Impedance::diagonal(M, D, K);
  mpic::Limits lim(6);
  lim.delta_u_min.setConstant(-0.1);
  lim.delta_u_max.setConstant(0.1);
  lim.position_min[0] = -0.006;
  lim.velocity_max[0] = lim.velocity_max[1] = 0.02;
  lim.acceleration_min[1] = -0.4;
  mpic::MpicSettings ms;
  ms.dt = dt;
  ms.horizon = H;
  mpic::MPIC mp(imp, lim, ms);
  mpic::ArmSettings as;
  as.dt = dt;
  mpic::ArmController ctl(arm, imp, as, ic ? nullptr : &mp);

  Eigen::VectorXd q = Eigen::VectorXd::Zero(n), dq = Eigen::VectorXd::Zero(n);
  if (n == 7) q << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
  const auto [R0, x0] = arm.frame_placement(q);
  ctl.set_task_origin(x0);
  ctl.set_R_ref(R0);
  ctl.set_posture(q, Eigen::VectorXd::Constant(n, 10.0), Eigen::VectorXd::Constant(n, 4.0));
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  std::vector<double> t_step, t_dyn;
  t_step.reserve(steps);
  const double r = 0.05, w = M_PI;  // 5 cm, 2 s per turn
  const int sub = 4;
  const double h = dt / sub;
  int solved = 0, active = 0;
  for (int k = 0; k < steps; ++k) {
    in.t = k * dt;
    in.q = q;
    in.dq = dq;
    for (int j = 0; j < ctl.horizon(); ++j) {
      const double t = (k + j) * dt, s = std::min(1.0, t);  // ramp in over 1 s
      const double th = w * t;
      in.p_ref.row(j).setZero();
      in.v_ref.row(j).setZero();
      in.a_ref.row(j).setZero();
      in.p_ref(j, 0) = s * r * (std::cos(th) - 1.0);
      in.p_ref(j, 1) = s * r * std::sin(th);
      in.v_ref(j, 0) = -s * r * w * std::sin(th);
      in.v_ref(j, 1) = s * r * w * std::cos(th);
      in.a_ref(j, 0) = -s * r * w * w * std::cos(th);
      in.a_ref(j, 1) = -s * r * w * w * std::sin(th);
    }
    ctl.step(in, out);
    t_step.push_back(out.step_time);
    if (mpic::is_solved(out.status)) ++solved;
    if (out.slack > 0.0 || out.iterations > 0) ++active;
    const auto t0 = std::chrono::steady_clock::now();
    ctl.task_state(q, dq, out.p, out.v);  // the dynamics terms alone (Pinocchio)
    t_dyn.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    for (int s = 0; s < sub; ++s) {  // plant: q̈ = ABA(q, q̇, τ)
      // Eigen::Ref arguments and the explicit convention match the instantiation compiled into
      // libpinocchio (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION): no re-instantiation here
      pinocchio::aba(pm, pd, Eigen::Ref<const Eigen::VectorXd>(q), Eigen::Ref<const Eigen::VectorXd>(dq),
                     Eigen::Ref<const Eigen::VectorXd>(out.tau), pinocchio::Convention::LOCAL);
      dq += h * pd.ddq;
      q += h * dq;
    }
  }
  const Stats a = stats(t_step), b = stats(t_dyn);
  std::printf("arm step (%s, H=%d, dt=%g ms, n=%d, %d steps; %d solved, %d with QP iterations or slack)\n",
              ic ? "IC" : "MPIC", ctl.horizon(), dt * 1e3, n, steps, solved, active);
  std::printf("%-28s %10s %10s %10s\n", "[us]", "median", "p99", "max");
  std::printf("%-28s %10.2f %10.2f %10.2f\n", "step (C++)", a.median, a.p99, a.max);
  std::printf("%-28s %10.2f %10.2f %10.2f\n", "task_state (kinematics+dyn)", b.median, b.p99, b.max);
  return 0;
}
