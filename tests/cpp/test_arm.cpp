// The arm controller's step(): no allocation, finite torques within the limits, on a closed loop
// (a rigid-body plant integrated with Pinocchio's ABA) with adversarial inputs mixed in.
#include <gtest/gtest.h>

#include <mpic/arm/arm_controller.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/parsers/mjcf.hpp>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "alloc_tracker.hpp"
#include "common.hpp"

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

struct Loop {
  long allocs = 0;
  int steps = 0, braked = 0, finite = 0, within = 0;
};

/// `steps` ticks of the iiwa 14 under the controller; every `adversarial`-th tick gets a bad input.
Loop run_loop(mpic::ArmController& ctl, int steps, unsigned seed, bool adversarial, bool external = false) {
  pinocchio::Model pm;
  pinocchio::mjcf::buildModel(MPIC_TEST_IIWA_XML, pm);
  pinocchio::Data pd(pm);
  const int n = ctl.dof();
  const double dt = ctl.settings().dt;
  Eigen::VectorXd q(n), dq = Eigen::VectorXd::Zero(n);
  q << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  mpic::ArmController* twin = nullptr;  // for external dynamics: the terms come from a second controller
  std::unique_ptr<mpic::ArmController> owner;
  if (external) {
    owner = std::make_unique<mpic::ArmController>(mpic::ArmModel(MPIC_TEST_IIWA_XML, "tip"), ctl.impedance());
    twin = owner.get();
  }
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, 11);
  const double bad[] = {kNaN, kInf, -kInf, 1e300};
  Loop r;
  for (int k = 0; k < steps; ++k) {
    in.t = k * dt;
    in.q = q;
    in.dq = dq;
    in.wrench.setZero();
    in.wrench[2] = (k > steps / 3 && k < steps / 2) ? -8.0 : 0.0;
    in.use_wrench_ff = (k % 2 == 0);
    in.wrench_ff = in.wrench;
    for (int j = 0; j < ctl.horizon(); ++j) {
      const double t = (k + j) * dt;
      in.p_ref.row(j).setZero();
      in.v_ref.row(j).setZero();
      in.a_ref.row(j).setZero();
      in.p_ref(j, 0) = 0.03 * std::sin(2.0 * t);
      in.v_ref(j, 0) = 0.06 * std::cos(2.0 * t);
      in.a_ref(j, 0) = -0.12 * std::sin(2.0 * t);
    }
    in.brake = false;
    in.malformed = false;
    in.use_tau_last = (k % 3 == 0);
    in.tau_last.setZero();
    if (external) {
      Eigen::Matrix<double, 6, 1> p, v;
      twin->task_state(q, dq, p, v);
      in.dynamics = twin->dynamics();
      in.use_dynamics = true;
    }
    if (adversarial && k % 5 == 2) {
      switch (pick(rng)) {
        case 0: in.q[k % n] = bad[k % 4]; break;
        case 1: in.dq[k % n] = bad[k % 4]; break;
        case 2: in.wrench[k % 6] = bad[k % 4]; break;
        case 3: in.p_ref(0, k % 6) = bad[k % 4]; break;
        case 4: in.t = (k - 3) * dt; break;  // stale
        case 5: in.brake = true; break;
        case 6: in.malformed = true; break;
        case 7: in.a_ref(ctl.horizon() - 1, 1) = bad[k % 4]; break;
        case 8: in.tau_last[k % n] = bad[k % 4]; break;
        case 9: in.wrench_ff[k % 6] = bad[k % 4]; in.use_wrench_ff = true; break;
        case 10: in.t = kNaN; break;
        default: in.wrench[0] = 1e5; break;  // huge but finite
      }
    }
    {
      Tracker t;
      ctl.step(in, out);
      r.allocs += t.count();
    }
    ++r.steps;
    if (out.flags & mpic::kArmFlagBrake) ++r.braked;
    if (out.tau.allFinite() && out.u.allFinite() && out.p.allFinite() && out.v.allFinite()) ++r.finite;
    if ((out.tau.cwiseAbs().array() <= ctl.torque_limits().array() + 1e-9).all()) ++r.within;
    // plant: M q̈ + C + G = τ − Jᵀ f (eq. 1), semi-implicit Euler in 4 substeps
    for (int s = 0; s < 4; ++s) {
      // Eigen::Ref arguments and the explicit convention match the instantiation compiled into
      // libpinocchio (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION): no re-instantiation here
      pinocchio::aba(pm, pd, Eigen::Ref<const Eigen::VectorXd>(q), Eigen::Ref<const Eigen::VectorXd>(dq),
                     Eigen::Ref<const Eigen::VectorXd>(out.tau), pinocchio::Convention::LOCAL);
      dq += 0.25 * dt * pd.ddq;
      q += 0.25 * dt * dq;
    }
  }
  return r;
}

mpic::ArmModel iiwa() {
  mpic::ArmModel arm(MPIC_TEST_IIWA_XML, "tip");
  Eigen::VectorXd lim(7);
  lim << 320, 320, 176, 176, 110, 40, 40;  // [N m], iiwa 14 data sheet
  arm.set_torque_limits(lim);
  return arm;
}

}  // namespace

TEST(ArmNoAlloc, IcClosedLoopWithBadInputs) {
  mpic::ArmSettings s;
  s.compensate_damping = true;
  s.velocity_lead = 0.004;
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s);
  Eigen::VectorXd kq = Eigen::VectorXd::Constant(7, 10.0), dq = Eigen::VectorXd::Constant(7, 4.0);
  ctl.set_posture(Eigen::VectorXd(), kq, dq);
  const Loop r = run_loop(ctl, 2000, 1, true);
  EXPECT_EQ(r.allocs, 0);
  EXPECT_EQ(r.finite, r.steps);
  EXPECT_EQ(r.within, r.steps);
  EXPECT_GT(r.braked, 20);
}

TEST(ArmNoAlloc, MpicPaperConstraintsFrankaOutputStage) {
  mpic::MpicSettings ms;
  ms.dt = 0.001;
  mpic::MPIC mp(mpic_test::paper_impedance(), mpic_test::paper_limits(true), ms);
  mpic::ArmSettings s;
  s.dt = 0.001;
  s.robot_adds_gravity = false;
  s.torque_cutoff = 100.0;
  s.max_torque_rate = 1000.0;
  s.velocity_cutoff = 50.0;
  s.compensate_coulomb = true;
  mpic::ArmModel arm = iiwa();
  arm.set_coulomb_friction(Eigen::VectorXd::Constant(7, 0.3));
  mpic::ArmController ctl(arm, mpic_test::paper_impedance(), s, &mp);
  const Loop r = run_loop(ctl, 2000, 2, true);
  EXPECT_EQ(r.allocs, 0);
  EXPECT_EQ(r.finite, r.steps);
  EXPECT_EQ(r.within, r.steps);
}

TEST(ArmNoAlloc, ExternalDynamics) {
  mpic::ArmModel ext = mpic::ArmModel::external(7);
  ext.set_torque_limits(iiwa().torque_limits());
  mpic::ArmSettings s;
  s.robot_adds_gravity = true;
  mpic::ArmController ctl(ext, mpic_test::paper_impedance(), s);
  const Loop r = run_loop(ctl, 500, 3, true, true);
  EXPECT_EQ(r.allocs, 0);
  EXPECT_EQ(r.finite, r.steps);
}

TEST(ArmNoAlloc, CleanLoopNeverBrakesAndTracks) {
  mpic::MPIC mp(mpic_test::paper_impedance(), mpic::Limits(6));
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), {}, &mp);
  Eigen::VectorXd q0(7);
  q0 << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
  const auto placement = ctl.model().frame_placement(q0);
  ctl.set_task_origin(placement.second);
  ctl.set_R_ref(placement.first);
  const Loop r = run_loop(ctl, 1500, 4, false);
  EXPECT_EQ(r.allocs, 0);
  EXPECT_EQ(r.braked, 0);
  EXPECT_EQ(ctl.status_counts()[static_cast<int>(mpic::Status::kOptimal)], 1500u);
}

TEST(ArmNoAlloc, TrackerSeesAllocationsInThisExecutable) {
  // make_input() allocates (it sizes every buffer): the tracker must count it.
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance());
  long n = 0;
  {
    Tracker t;
    mpic::ArmInput in = ctl.make_input();
    n = t.count();
  }
  EXPECT_GT(n, 0);
}

TEST(ArmNoAlloc, SensorWrench) {
  // the F/T reading at the ee point (C++ kinematics): no allocation, the tool's weight added
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance());
  ctl.set_ft_sensor("ft_site", 0.5, Eigen::Vector3d(0.0, 0.0, 0.03));
  Eigen::VectorXd q(7);
  q << 0.1, 0.8, -0.2, -1.5, 0.3, 0.7, 0.2;
  mpic::Vector6d w = mpic::Vector6d::Zero(), f, ff;
  w[2] = 3.0;
  long n = 0;
  bool ok = false;
  {
    Tracker t;
    for (int k = 0; k < 100; ++k) ok = ctl.sensor_wrench(q, w, f, ff);
    n = t.count();
  }
  EXPECT_TRUE(ok);
  EXPECT_EQ(n, 0);
  EXPECT_NEAR((f - ff).head<3>()[2], -0.5 * 9.81, 1e-12);  // the weight, world z
  EXPECT_NEAR(ff.head<3>().norm(), 3.0, 1e-12);             // a rotation keeps the force's size
  q[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ctl.sensor_wrench(q, w, f, ff));
}

// The joint-limit rows (include/mpic/arm/joint_limits.hpp) on a closed loop with the rigid-body
// plant (Pinocchio's ABA, which knows no joint limits): a reference 1 m out of reach under IC
// and MPIC; no allocation, and no joint comes closer to its range than the margin allows.
namespace {
struct ReachRun {
  long allocs = 0;
  double closest = 1e9;  // [rad] to the model's range
  double peak_speed = 0.0;  // [rad/s] / the velocity limit
  bool limit_flag = false;
  bool rows_flag = false;
  double peak_task = 0.0;  // [m/s] the largest |ṗ| of a translational axis
};

ReachRun reach_out(mpic::ArmController& ctl, const Eigen::Vector3d& target, int steps) {
  pinocchio::Model pm;
  pinocchio::mjcf::buildModel(MPIC_TEST_IIWA_XML, pm);
  pinocchio::Data pd(pm);
  const int n = ctl.dof();
  const double dt = ctl.settings().dt;
  Eigen::VectorXd q(n), dq = Eigen::VectorXd::Zero(n);
  q << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
  const auto placement = ctl.model().frame_placement(q);
  ctl.set_task_origin(placement.second);
  ctl.set_R_ref(placement.first);
  const Eigen::VectorXd lo = ctl.model().position_lower(), hi = ctl.model().position_upper();
  const Eigen::VectorXd vmax = ctl.model().velocity_limits();
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  ReachRun r;
  for (int k = 0; k < steps; ++k) {
    in.t = k * dt;
    in.q = q;
    in.dq = dq;
    const double s = std::min(1.0, k * dt / 2.0);  // the reference moves out over 2 s
    for (int j = 0; j < ctl.horizon(); ++j) {
      in.p_ref.row(j).setZero();
      in.p_ref.row(j).head<3>() = s * target.transpose();
    }
    {
      Tracker t;
      ctl.step(in, out);
      r.allocs += t.count();
    }
    if (out.flags & (mpic::kArmFlagJointLimit | mpic::kArmFlagJointVelocityLimit)) r.limit_flag = true;
    if (out.flags & mpic::kArmFlagJointLimitRows) r.rows_flag = true;
    r.peak_task = std::max(r.peak_task, out.v.head<3>().cwiseAbs().maxCoeff());
    for (int sub = 0; sub < 4; ++sub) {
      pinocchio::aba(pm, pd, Eigen::Ref<const Eigen::VectorXd>(q), Eigen::Ref<const Eigen::VectorXd>(dq),
                     Eigen::Ref<const Eigen::VectorXd>(out.tau), pinocchio::Convention::LOCAL);
      dq += 0.25 * dt * pd.ddq;
      q += 0.25 * dt * dq;
    }
    r.closest = std::min(r.closest, std::min((q - lo).minCoeff(), (hi - q).minCoeff()));
    r.peak_speed = std::max(r.peak_speed, (dq.cwiseAbs().array() / vmax.array()).maxCoeff());
  }
  return r;
}
}  // namespace

TEST(ArmJointLimits, OutOfReachUnderIcAndMpicKeepsTheRanges) {
  const Eigen::Vector3d targets[] = {{1.0, 0.0, -0.45}, {0.0, 1.2, 0.0}, {-0.2, 0.0, 1.0}};
  for (int kind = 0; kind < 2; ++kind) {
    for (const auto& target : targets) {
      mpic::MPIC mp(mpic_test::paper_impedance(), mpic::Limits(6));
      mpic::ArmSettings s;
      mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s, kind ? &mp : nullptr);
      ctl.set_posture(Eigen::VectorXd(), Eigen::VectorXd::Constant(7, 10.0), Eigen::VectorXd::Constant(7, 4.0));
      const ReachRun r = reach_out(ctl, target, 3000);
      EXPECT_EQ(r.allocs, 0);
      EXPECT_TRUE(r.limit_flag) << "target " << target.transpose();
      // the rows keep the margin (0.05 rad) up to what the true dynamics add (< 1 deg)
      EXPECT_GT(r.closest, s.joint_limits.position_margin - 0.0175) << "kind " << kind << " target " << target.transpose();
      EXPECT_LE(r.peak_speed, 1.0) << "kind " << kind << " target " << target.transpose();
      mpic::ArmSettings off;
      off.joint_limits.enabled = false;
      mpic::MPIC mp2(mpic_test::paper_impedance(), mpic::Limits(6));
      mpic::ArmController raw(iiwa(), mpic_test::paper_impedance(), off, kind ? &mp2 : nullptr);
      raw.set_posture(Eigen::VectorXd(), Eigen::VectorXd::Constant(7, 10.0), Eigen::VectorXd::Constant(7, 4.0));
      const ReachRun w = reach_out(raw, target, 3000);
      EXPECT_TRUE(w.closest < s.joint_limits.position_margin - 0.0175 || w.peak_speed > 1.0)
          << "without the rows the case must leave them (kind " << kind << ")";
    }
  }
}

// The MPIC's joint-limit rows (JR1)-(JR4) with the filter (JL3) off (the singular zone's least
// squares still acts) on the same closed loop, with a task speed bound of 0.15 m/s per axis: no
// allocation (the rows are rewritten in place every tick), no joint within 1 deg of its range,
// the task speed bound held to 5 %, the joint speeds within 5 % of their limits (measured 1.008
// of the limit: the rows bound the task part J+ p' of q', not the posture's nullspace share).
TEST(ArmJointLimits, MpicQpRowsWithoutTheFilterKeepTheRangesOutOfReach) {
  const Eigen::Vector3d targets[] = {{1.0, 0.0, -0.45}, {0.0, 1.2, 0.0}, {-0.2, 0.0, 1.0}};
  mpic::Limits lim(6);
  for (int a = 0; a < 3; ++a) lim.velocity_min[a] = -0.15, lim.velocity_max[a] = 0.15;
  for (const auto& target : targets) {
    mpic::MPIC mp(mpic_test::paper_impedance(), lim);
    mpic::ArmSettings s;
    s.joint_limits.filter = false;
    mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s, &mp);
    EXPECT_TRUE(ctl.joint_limit_rows_active());
    ctl.set_posture(Eigen::VectorXd(), Eigen::VectorXd::Constant(7, 10.0), Eigen::VectorXd::Constant(7, 4.0));
    const ReachRun r = reach_out(ctl, target, 3000);
    EXPECT_EQ(r.allocs, 0);
    EXPECT_TRUE(r.rows_flag) << "target " << target.transpose();
    EXPECT_GT(r.closest, 0.0175) << "target " << target.transpose();
    EXPECT_LE(r.peak_task, 1.05 * 0.15) << "target " << target.transpose();
    EXPECT_LE(r.peak_speed, 1.05) << "target " << target.transpose();
    mpic::MPIC mp_off(mpic_test::paper_impedance(), lim);
    mpic::ArmSettings off = s;
    off.joint_limits.qp_rows = false;
    mpic::ArmController no_rows(iiwa(), mpic_test::paper_impedance(), off, &mp_off);
    EXPECT_FALSE(no_rows.joint_limit_rows_active());
  }
}

// The IC's task speed filter (TV1)-(TV2) on the same closed loop: the tool's speed J(q) q̇ of
// the rigid-body plant stays within the bound per axis (to 5 %), no allocation; without the
// filter the same IC runs faster than the bound.
TEST(ArmJointLimits, IcTaskSpeedFilterKeepsTheBoundOutOfReach) {
  const Eigen::Vector3d targets[] = {{1.0, 0.0, -0.45}, {0.0, 1.2, 0.0}};
  const double bound = 0.15;
  mpic::Vector6d lo, hi;
  lo << -bound, -bound, -bound, -INFINITY, -INFINITY, -INFINITY;
  hi = -lo;
  for (const auto& target : targets) {
    double peak[2] = {0.0, 0.0};
    for (int on = 0; on < 2; ++on) {
      mpic::ArmSettings s;
      s.task_velocity_filter = on != 0;
      mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s);
      ctl.set_task_velocity_limits(lo, hi);
      EXPECT_EQ(ctl.task_velocity_filter_active(), on != 0);
      ctl.set_posture(Eigen::VectorXd(), Eigen::VectorXd::Constant(7, 10.0), Eigen::VectorXd::Constant(7, 4.0));
      // the loop of reach_out with the tool speed recorded
      pinocchio::Model pm;
      pinocchio::mjcf::buildModel(MPIC_TEST_IIWA_XML, pm);
      pinocchio::Data pd(pm);
      const double dt = s.dt;
      Eigen::VectorXd q(7), dq = Eigen::VectorXd::Zero(7);
      q << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
      const auto placement = ctl.model().frame_placement(q);
      ctl.set_task_origin(placement.second);
      ctl.set_R_ref(placement.first);
      mpic::ArmInput in = ctl.make_input();
      mpic::ArmOutput out = ctl.make_output();
      long allocs = 0;
      mpic::Vector6d p, v;
      for (int k = 0; k < 3000; ++k) {
        in.t = k * dt;
        in.q = q;
        in.dq = dq;
        in.p_ref.row(0).setZero();
        in.p_ref.row(0).head<3>() = std::min(1.0, k * dt / 2.0) * target.transpose();
        {
          Tracker t;
          ctl.step(in, out);
          allocs += t.count();
        }
        for (int sub = 0; sub < 4; ++sub) {
          pinocchio::aba(pm, pd, Eigen::Ref<const Eigen::VectorXd>(q), Eigen::Ref<const Eigen::VectorXd>(dq),
                         Eigen::Ref<const Eigen::VectorXd>(out.tau), pinocchio::Convention::LOCAL);
          dq += 0.25 * dt * pd.ddq;
          q += 0.25 * dt * dq;
        }
        ASSERT_TRUE(ctl.task_state(q, dq, p, v));
        peak[on] = std::max(peak[on], v.head<3>().cwiseAbs().maxCoeff());
      }
      EXPECT_EQ(allocs, 0);
      if (on) EXPECT_GT(ctl.events().task_velocity_steps, 0u);
    }
    EXPECT_LE(peak[1], 1.05 * bound) << "target " << target.transpose();
    EXPECT_GT(peak[0], 1.2 * bound) << "without the filter IC must break the bound (target " << target.transpose() << ")";
  }
}
// Collision and model-mismatch detection (include/mpic/arm/collision.hpp) on the closed loop
// with the rigid-body plant: the plant gets a joint torque the controller does not know (a
// push on a link: a fast step; a wrong model: present from the start); no allocation.
namespace {

struct Detect {
  long allocs = 0;
  int first_collision = -1, first_mismatch = -1, brake_steps = 0, within = 0, steps = 0;
  double max_speed_after = 0.0;  // max |q̇| 0.3 s after the collision
  Eigen::VectorXd tau_rest, q_end;
};

Detect run_detect(mpic::ArmController& ctl, int steps, int push_step, const Eigen::VectorXd& tau_push,
                  const Eigen::VectorXd& tau_bias) {
  pinocchio::Model pm;
  pinocchio::mjcf::buildModel(MPIC_TEST_IIWA_XML, pm);
  pinocchio::Data pd(pm);
  const int n = ctl.dof();
  const double dt = ctl.settings().dt;
  Eigen::VectorXd q(n), dq = Eigen::VectorXd::Zero(n), tau(n);
  q << 0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0;
  const auto placement = ctl.model().frame_placement(q);
  ctl.set_task_origin(placement.second);
  ctl.set_R_ref(placement.first);
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  Detect r;
  for (int k = 0; k < steps; ++k) {
    in.t = k * dt;
    in.q = q;
    in.dq = dq;
    {
      Tracker t;
      ctl.step(in, out);
      r.allocs += t.count();
    }
    ++r.steps;
    if ((out.tau.cwiseAbs().array() <= ctl.torque_limits().array() + 1e-9).all()) ++r.within;
    if (r.first_collision < 0 && (out.flags & mpic::kArmFlagCollision)) r.first_collision = k;
    if (r.first_mismatch < 0 && (out.flags & mpic::kArmFlagModelMismatch)) r.first_mismatch = k;
    if (out.flags & mpic::kArmFlagBrake) ++r.brake_steps;
    if (r.first_collision >= 0 && k > r.first_collision + static_cast<int>(0.3 / dt))
      r.max_speed_after = std::max(r.max_speed_after, dq.cwiseAbs().maxCoeff());
    tau = out.tau + tau_bias;
    if (k >= push_step && push_step >= 0) tau += tau_push;  // the push acts on the plant only
    for (int s = 0; s < 4; ++s) {
      pinocchio::aba(pm, pd, Eigen::Ref<const Eigen::VectorXd>(q), Eigen::Ref<const Eigen::VectorXd>(dq),
                     Eigen::Ref<const Eigen::VectorXd>(tau), pinocchio::Convention::LOCAL);
      dq += 0.25 * dt * pd.ddq;
      q += 0.25 * dt * dq;
    }
  }
  r.tau_rest = out.tau;
  r.q_end = q;
  return r;
}

}  // namespace

TEST(ArmDetection, PushOnALinkStopsThroughTheBrakingPath) {
  for (bool mpc : {false, true}) {
    mpic::MPIC mp(mpic_test::paper_impedance(), mpic::Limits(6));
    mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), {}, mpc ? &mp : nullptr);
    Eigen::VectorXd push = Eigen::VectorXd::Zero(7), none = Eigen::VectorXd::Zero(7);
    push[1] = 40.0;  // [N m] on joint 2, above its threshold 0.06 x 320 = 19.2 N m
    const Detect r = run_detect(ctl, 1500, 500, push, none);
    EXPECT_EQ(r.allocs, 0);
    EXPECT_EQ(r.within, r.steps);
    ASSERT_GE(r.first_collision, 500) << "no false alarm before the push";
    // the observer's lag 1/K_O = 20 ms: 40 N m crosses 19.2 N m after ln(40/20.8) / 50 s = 13 ms
    EXPECT_LE(r.first_collision, 500 + 15) << "detected within 30 ms";
    EXPECT_EQ(r.brake_steps, 1500 - r.first_collision);  // braking on every step from then on
    EXPECT_EQ(r.first_mismatch, -1);
    EXPECT_EQ(ctl.events().collision_joint, 1);
    EXPECT_NEAR(ctl.events().collision_threshold, 19.2, 1e-9);
  }
}

TEST(ArmDetection, CompliantReactionAndMismatchAndReset) {
  mpic::ArmSettings s;
  s.detection.collision_compliant = true;
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s);
  Eigen::VectorXd push = Eigen::VectorXd::Zero(7), none = Eigen::VectorXd::Zero(7);
  push[3] = -25.0;  // joint 4, threshold 0.06 x 176 = 10.6 N m
  const Detect r = run_detect(ctl, 1000, 400, push, none);
  EXPECT_EQ(r.allocs, 0);
  EXPECT_GE(r.first_collision, 400);
  EXPECT_LE(r.first_collision, 420);
  EXPECT_EQ(r.brake_steps, 0);  // compliant: no braking command
  EXPECT_EQ(ctl.events().collision_joint, 3);
  // a wrong model: the plant carries a constant torque the model lacks, from the start
  ctl.reset();
  Eigen::VectorXd bias = Eigen::VectorXd::Zero(7);
  bias[1] = 15.0;  // joint 2, mismatch threshold 0.03 x 320 = 9.6 N m
  const Detect m = run_detect(ctl, 600, -1, none, bias);
  EXPECT_EQ(m.allocs, 0);
  EXPECT_EQ(m.first_collision, -1) << "a mismatch present from the start is no collision";
  // warm-up 0.3 s, then sustained for 0.5 s: flagged from step 150 + 250
  EXPECT_GE(m.first_mismatch, 150 + 249);
  EXPECT_LE(m.first_mismatch, 150 + 252);
  EXPECT_EQ(m.brake_steps, 0);  // default reaction: keep running
  EXPECT_EQ(ctl.events().mismatch_joint, 1);
}

TEST(ArmDetection, SettingsAreValidatedNamingTheField) {
  auto expect_error = [](mpic::ArmSettings s, const char* what) {
    try {
      mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s);
      ADD_FAILURE() << "no error for " << what;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  mpic::ArmSettings s;
  s.detection.collision_fraction = -0.1;
  expect_error(s, "collision_fraction");
  s = {};
  s.detection.collision_max = 1.0;  // below collision_min 2
  expect_error(s, "collision_max [N m]: must be >= collision_min");
  s = {};
  s.detection.mismatch_time = std::numeric_limits<double>::quiet_NaN();
  expect_error(s, "mismatch_time");
  s = {};
  s.detection.baseline_time = 0.001;
  expect_error(s, "baseline_time");
}

// The small Cholesky factors of the per-tick work (include/mpic/arm/small_cholesky.hpp) against
// Eigen's LLT and an SVD, on seeded random matrices: the same solutions to 1e-14 κ (κ the
// condition number; 1e-12 for κ ≤ 100), where κ bounds what either may differ by.
TEST(ArmSmallCholesky, MatchesEigenLltAndTheSvdOnSeededRandomMatrices) {
  std::mt19937 rng(30);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto randn = [&](int r, int c) {
    Eigen::MatrixXd X(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) X(i, j) = g(rng);
    return X;
  };
  auto cond = [](const Eigen::MatrixXd& A) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(A);
    return es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
  };
  for (int trial = 0; trial < 300; ++trial) {
    // 6 × 6: A = B Bᵀ + c I, B of rank 1..6 (the damped J Jᵀ of a singular pose too)
    const int k = 1 + trial % 6;
    const double c = std::pow(10.0, -4.0 + 4.0 * u(rng));
    const Eigen::MatrixXd B = randn(6, k);
    const Eigen::Matrix<double, 6, 6> A = B * B.transpose() + c * Eigen::MatrixXd::Identity(6, 6);
    const double tol = 1e-14 * std::max(100.0, cond(A));
    mpic::detail::FixedCholesky<6> ch;
    ASSERT_TRUE(ch.factor(A));
    const Eigen::Matrix<double, 6, 1> b = randn(6, 1);
    const Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(A);
    const Eigen::Matrix<double, 6, 1> x_ref = llt.solve(b);
    Eigen::Matrix<double, 6, 1> x = b;
    ch.solve_in_place(x);
    EXPECT_LE((x - x_ref).norm(), tol * x_ref.norm()) << "trial " << trial;
    Eigen::Matrix<double, 6, 1> x2 = b;  // the solve on Eigen's own factor (the σ_min estimate)
    mpic::detail::cholesky_solve_in_place<6>(llt.matrixLLT(), x2.data());
    EXPECT_LE((x2 - x_ref).norm(), tol * x_ref.norm()) << "trial " << trial;
    // the rows' damped J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (JR1) against the SVD: V σ/(σ² + λ²) Uᵀ
    const int n = 6 + trial % 3;
    Eigen::Matrix<double, 6, Eigen::Dynamic> J = randn(6, n);
    if (trial % 4 == 0) J.row(5) = J.row(4) * (1.0 + 1e-9);  // a singular pose
    const double lam = std::pow(10.0, -3.0 + 2.0 * u(rng));
    const Eigen::Matrix<double, 6, 6> AJ = J * J.transpose() + lam * lam * Eigen::MatrixXd::Identity(6, 6);
    ASSERT_TRUE(ch.factor(AJ));
    Eigen::Matrix<double, Eigen::Dynamic, 6> P = J.transpose();
    ch.solve_right_in_place(P);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::VectorXd s = svd.singularValues();
    const Eigen::VectorXd d = s.cwiseQuotient((s.array().square() + lam * lam).matrix());
    const Eigen::MatrixXd P_ref = svd.matrixV() * d.asDiagonal() * svd.matrixU().transpose();
    const double tolJ = 1e-14 * std::max(100.0, cond(AJ));
    EXPECT_LE((P - P_ref).norm(), tolJ * P_ref.norm()) << "trial " << trial;
    // n × n on a gathered subset of the joints (the filter's active-set step)
    const int nj = 3 + trial % 8;
    const Eigen::MatrixXd Bj = randn(nj, nj);
    const Eigen::MatrixXd H = Bj * Bj.transpose() + (1e-3 + u(rng)) * Eigen::MatrixXd::Identity(nj, nj);
    std::vector<int> f;
    for (int i = 0; i < nj; ++i)
      if (u(rng) < 0.7) f.push_back(i);
    const int m = static_cast<int>(f.size());
    Eigen::MatrixXd Hf(m, m);
    for (int a = 0; a < m; ++a)
      for (int bb = 0; bb < m; ++bb) Hf(a, bb) = H(f[a], f[bb]);
    mpic::detail::JointCholesky jc;
    jc.resize(nj);
    ASSERT_TRUE(jc.factor([&](int a, int bb) { return H(f[a], f[bb]); }, m));
    Eigen::VectorXd r = randn(m, 1);
    const Eigen::VectorXd y_ref = m ? Eigen::VectorXd(Hf.llt().solve(r)) : Eigen::VectorXd();
    jc.solve_in_place(r.data());
    if (m) EXPECT_LE((r - y_ref).norm(), 1e-14 * std::max(100.0, cond(Hf)) * y_ref.norm()) << "trial " << trial;
  }
  // not positive definite, or not finite: refused
  mpic::detail::FixedCholesky<6> ch;
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Identity();
  A(3, 3) = -1.0;
  EXPECT_FALSE(ch.factor(A));
  A(3, 3) = kNaN;
  EXPECT_FALSE(ch.factor(A));
  mpic::detail::JointCholesky jc;
  jc.resize(3);
  EXPECT_FALSE(jc.factor(Eigen::MatrixXd::Identity(4, 4), 4));  // larger than its storage
}

// The rows' J⁺ inside the arm step, on seeded random joint states of the iiwa 14 (near its
// ranges and singular poses too): Jᵀ (J Jᵀ + λ² I)⁻¹ of the step's own J, by the SVD.
TEST(ArmSmallCholesky, RowsPseudoInverseOfTheStepEqualsTheSvd) {
  mpic::Limits lim(6);
  for (int a = 0; a < 3; ++a) lim.velocity_min[a] = -0.15, lim.velocity_max[a] = 0.15;
  mpic::MPIC mp(mpic_test::paper_impedance(), lim);
  mpic::ArmSettings s;
  s.observer_gain = 0.0;  // the states jump from step to step: the detection would stop the arm
  mpic::ArmController ctl(iiwa(), mpic_test::paper_impedance(), s, &mp);
  ASSERT_TRUE(ctl.joint_limit_rows_active());
  const mpic::JointLimitFilter& jl = ctl.joint_limit_filter();
  std::mt19937 rng(3030);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  const double lam = s.joint_limits.row_damping;
  for (int k = 0; k < 200; ++k) {
    for (int i = 0; i < 7; ++i) {
      const double lo = jl.lower()[i], hi = jl.upper()[i];
      in.q[i] = k % 5 == 0 ? 0.0 : lo + (hi - lo) * u(rng);  // q = 0: the stretched, singular pose
      in.dq[i] = (u(rng) - 0.5);
    }
    in.t = kNaN;
    ctl.step(in, out);
    ASSERT_FALSE(out.flags & mpic::kArmFlagBrake) << "step " << k;
    const Eigen::MatrixXd J = ctl.dynamics().J;
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::VectorXd sv = svd.singularValues();
    const Eigen::VectorXd d = sv.cwiseQuotient((sv.array().square() + lam * lam).matrix());
    const Eigen::MatrixXd P_ref = svd.matrixV() * d.asDiagonal() * svd.matrixU().transpose();
    const double kappa = (sv[0] * sv[0] + lam * lam) / (lam * lam);
    EXPECT_LE((ctl.joint_limit_rows_pinv() - P_ref).norm(), 1e-14 * std::max(100.0, kappa) * P_ref.norm())
        << "step " << k;
  }
}
