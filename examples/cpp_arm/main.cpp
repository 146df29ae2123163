// The iiwa 14 under the mpic arm controller, in a closed loop with MuJoCo's C API.
//
//   mpic_arm_mujoco MODEL.xml [DURATION_S]
//
// MuJoCo is the robot: it reports joint angles (positions only, as the paper's KUKA does: the
// controller estimates q̇ with a 50 Hz filtered derivative) and takes joint torques. Every 2 ms
// one ArmController::step turns the measurement into torques: MPIC (H = 5, the paper's
// impedance and Δu box, |v_x|, |v_y| ≤ 40 mm/s) on a 3 cm circle at 47 mm/s peak, and the
// nullspace posture. The controller's model is the same file read by Pinocchio. No wrench is
// measured here (free motion): ArmInput::wrench stays zero.
#include <mpic/arm/arm_controller.hpp>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s MODEL.xml [DURATION_S]\n", argv[0]);
    return 2;
  }
  const char* path = argv[1];
  const double duration = argc > 2 ? std::atof(argv[2]) : 2.0;  // [s]
  char err[1000] = "";
  mjModel* m = mj_loadXML(path, nullptr, err, sizeof err);
  if (!m) {
    std::fprintf(stderr, "MuJoCo cannot load %s: %s\n", path, err);
    return 2;
  }
  mjData* d = mj_makeData(m);
  const int key = mj_name2id(m, mjOBJ_KEY, "home");
  if (key >= 0) mj_resetDataKeyframe(m, d, key);
  mj_forward(m, d);

  // The controller: the same file through Pinocchio, the torque limits of the motors.
  mpic::ArmModel arm(path, "tip");
  const int n = arm.dof();
  Eigen::VectorXd limits(n);
  for (int i = 0; i < n; ++i) limits[i] = m->actuator_ctrlrange[2 * i + 1];  // [N m]
  arm.set_torque_limits(limits);

  Eigen::VectorXd M(6), D(6), K(6);  // the paper's impedance (section IV-B)
  M << 5, 5, 5, 2, 2, 2;              // [kg], [kg m²]
  D << 77.5, 77.5, 31.6, 63.2, 63.2, 63.2;
  K << 300, 300, 50, 500, 500, 500;
  const mpic::Impedance imp = mpic::Impedance::diagonal(M, D, K);
  mpic::Limits lim(6);
  lim.delta_u_min.setConstant(-0.1);  // [m/s² per step]
  lim.delta_u_max.setConstant(0.1);
  lim.velocity_min[0] = lim.velocity_min[1] = -0.04;  // [m/s], soft
  lim.velocity_max[0] = lim.velocity_max[1] = 0.04;
  mpic::MpicSettings ms;
  ms.dt = 0.002;  // [s], 500 Hz
  ms.horizon = 5;
  // free space here; with contact also set ms.force_feedthrough = true, so that the Δu box does not
  // rate-limit the impedance law's answer to a force change (docs/theory.md §8.9)
  mpic::MPIC mpic_ctrl(imp, lim, ms);
  mpic::ArmSettings s;
  s.dt = ms.dt;
  s.velocity_cutoff = 50.0;      // [Hz] q̇ from q
  s.compensate_damping = true;   // the file's joint damping
  mpic::ArmController ctl(arm, imp, s, &mpic_ctrl);

  Eigen::VectorXd q(n);
  for (int i = 0; i < n; ++i) q[i] = d->qpos[i];
  const auto [R0, x0] = arm.frame_placement(q);
  ctl.set_task_origin(x0);
  ctl.set_R_ref(R0);
  ctl.set_posture(q, Eigen::VectorXd::Constant(n, 10.0), Eigen::VectorXd::Constant(n, 4.0));

  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  const int nsub = static_cast<int>(std::lround(s.dt / m->opt.timestep));
  const int steps = static_cast<int>(std::lround(duration / s.dt));
  const double r = 0.03, w = 2.0 * M_PI / 4.0;  // 3 cm, 4 s per turn
  std::vector<double> times;
  double err_max = 0.0, v_max = 0.0;
  int braked = 0;
  for (int k = 0; k < steps; ++k) {
    in.t = d->time;
    for (int i = 0; i < n; ++i) in.q[i] = d->qpos[i];
    for (int j = 0; j < ctl.horizon(); ++j) {  // the circle, its rate ramped in over 1 s
      const double t = in.t + j * s.dt, a = std::min(t, 1.0);
      const double th = w * (t < 1.0 ? 0.5 * t * t : t - 0.5), thd = w * a, thdd = t < 1.0 ? w : 0.0;
      in.p_ref.row(j).setZero();
      in.v_ref.row(j).setZero();
      in.a_ref.row(j).setZero();
      in.p_ref(j, 0) = r * (std::cos(th) - 1.0);
      in.p_ref(j, 1) = r * std::sin(th);
      in.v_ref(j, 0) = -r * std::sin(th) * thd;
      in.v_ref(j, 1) = r * std::cos(th) * thd;
      in.a_ref(j, 0) = -r * (std::cos(th) * thd * thd + std::sin(th) * thdd);
      in.a_ref(j, 1) = r * (-std::sin(th) * thd * thd + std::cos(th) * thdd);
    }
    ctl.step(in, out);  // allocation-free
    for (int i = 0; i < n; ++i) d->ctrl[i] = out.tau[i];
    for (int i = 0; i < nsub; ++i) mj_step(m, d);
    times.push_back(out.step_time);
    if (out.flags & mpic::kArmFlagBrake) ++braked;
    if (k > 0) err_max = std::max(err_max, (out.p.head<2>() - in.p_ref.row(0).head<2>().transpose()).norm());
    v_max = std::max(v_max, out.v.head<2>().cwiseAbs().maxCoeff());
  }
  std::sort(times.begin(), times.end());
  std::printf("%d steps (%.1f s): max tracking error %.2f mm, max |v_x|, |v_y| %.1f mm/s (bound 40, soft), "
              "%d braked\nstep time median %.1f us, p99 %.1f us, max %.1f us\n",
              steps, duration, err_max * 1e3, v_max * 1e3, braked, times[times.size() / 2] * 1e6,
              times[static_cast<std::size_t>(0.99 * (times.size() - 1))] * 1e6, times.back() * 1e6);
  mj_deleteData(d);
  mj_deleteModel(m);
  const bool ok = braked == 0 && v_max <= 0.042 && err_max < 0.02 && out.tau.allFinite();
  return ok ? 0 : 1;
}
