// TorqueLaw (include/mpic/torque_law.hpp) on its own, against oracles that do not go through it:
//
//   M(q) q̈ + C(q, q̇) + G(q) = τ − Jᵀ f_ext                                   (1)
//   τ = M ν + C + G + Jᵀ f_ext   ⇒   q̈ = ν                                    (2)
//   p̈ = J q̈ + J̇ q̇                                                            (3)
//   ν = J⁺ (u − J̇ q̇),  J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹   ⇒   p̈ = u  (λ = 0)          (4)
//
// - the damped pseudo-inverse of eq. 4 from the SVD of J (J⁺ = V diag(σ / (σ² + λ²)) Uᵀ, λ from the
//   manipulability w = Π σ), not from J Jᵀ's Cholesky factor;
// - eq. 2 against Pinocchio's recursive Newton-Euler (rnea(q, q̇, ν) = M ν + C + G);
// - eq. 1 forward: τ − Jᵀ f through Pinocchio's articulated-body algorithm (aba) gives q̈ = ν back,
//   and the task acceleration p̈ of eq. 3, by central finite differences of the frame velocity
//   J(q) q̇ along that motion (no J̇ term of Pinocchio's), is the commanded u;
// - at rest with u = 0 and no wrench, τ is the gravity torque (computeGeneralizedGravity);
// - the posture torque Nᵀ τ₀ (dynamically consistent nullspace) moves the joints but not the task;
// - σ_min of J is estimated from above and reached by repeated calls.
// Seeded random states on the bundled iiwa 14, the shared reference models (Drake's iiwa 14 URDF,
// MuJoCo Menagerie's iiwa 14 MJCF; skipped when absent) and any model listed in
// MPIC_TEST_ARM_MODELS (paths separated by ':').
#include <gtest/gtest.h>

#include <mpic/torque_law.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/mjcf.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "alloc_tracker_decl.hpp"

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using mpic::Vector6d;

// ------------------------------------------------------------------ the models
struct Arm {
  std::string name;
  pinocchio::Model model;
  pinocchio::FrameIndex ee = 0;
};

bool ends_with(const std::string& s, const std::string& e) {
  return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0;
}

/// The model at `path` with a frame on its last joint, off its axis (so that J's linear rows
/// depend on the angular motion too). False when the file is absent.
bool load(const std::string& path, Arm& arm) {
  if (!std::ifstream(path).good()) return false;
  if (ends_with(path, ".urdf"))
    pinocchio::urdf::buildModel(path, arm.model);
  else
    pinocchio::mjcf::buildModel(path, arm.model);
  const auto last = static_cast<pinocchio::JointIndex>(arm.model.njoints - 1);
  const pinocchio::SE3 at(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.03, -0.02, 0.11));
  arm.ee = arm.model.addFrame(pinocchio::Frame("torque_law_test_ee", last, at, pinocchio::OP_FRAME));
  arm.name = path;
  return true;
}

std::string shared_dir() {
  const char* env = std::getenv("MPIC_SHARED_DIR");
  return env && *env ? std::string(env) : std::string(MPIC_TEST_SHARED_DIR);
}

/// The bundled iiwa, then every other model that is there.
std::vector<std::string> model_paths() {
  std::vector<std::string> p{MPIC_TEST_IIWA_XML, shared_dir() + "/robots/drake/iiwa14_no_collision_core.urdf",
                             shared_dir() + "/robots/menagerie/kuka_iiwa_14/iiwa14.xml"};
  if (const char* extra = std::getenv("MPIC_TEST_ARM_MODELS")) {
    std::string s(extra);
    for (std::size_t a = 0; a <= s.size();) {
      std::size_t b = s.find(':', a);
      if (b == std::string::npos) b = s.size();
      if (b > a) p.push_back(s.substr(a, b - a));
      a = b + 1;
    }
  }
  return p;
}

// ------------------------------------------------------------------ one state's terms, from Pinocchio
struct State {
  VectorXd q, dq;
};

State random_state(const pinocchio::Model& m, std::mt19937& rng, double speed) {
  VectorXd lo = m.lowerPositionLimit, hi = m.upperPositionLimit;
  for (int i = 0; i < m.nq; ++i) {  // a range the file leaves open: one turn
    if (!std::isfinite(lo[i]) || lo[i] < -M_PI) lo[i] = -M_PI;
    if (!std::isfinite(hi[i]) || hi[i] > M_PI) hi[i] = M_PI;
  }
  State s{VectorXd(m.nq), VectorXd(m.nv)};
  pinocchio::randomConfiguration(m, lo, hi, s.q);
  std::uniform_real_distribution<double> U(-speed, speed);
  for (int i = 0; i < m.nv; ++i) s.dq[i] = U(rng);
  return s;
}

/// J (world axes, about the frame's origin: rows [linear; angular]) at q.
Eigen::Matrix<double, 6, Eigen::Dynamic> jacobian(const Arm& a, pinocchio::Data& d, const VectorXd& q) {
  Eigen::Matrix<double, 6, Eigen::Dynamic> J = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, a.model.nv);
  pinocchio::computeFrameJacobian(a.model, d, q, a.ee, pinocchio::LOCAL_WORLD_ALIGNED, J);
  return J;
}

/// TaskDynamics of eqs. 1-3 the way a caller fills it: CRBA for M, RNEA for C + G and G, the frame
/// Jacobian and J̇ q̇ as the frame's classical acceleration at q̈ = 0.
mpic::TaskDynamics dynamics(const Arm& a, pinocchio::Data& d, const State& s) {
  const pinocchio::Model& m = a.model;
  mpic::TaskDynamics t(m.nv);
  pinocchio::crba(m, d, s.q);
  t.M = d.M.selfadjointView<Eigen::Upper>();
  t.Minv = t.M.inverse();
  t.nle = pinocchio::nonLinearEffects(m, d, s.q, s.dq);
  t.gravity = pinocchio::computeGeneralizedGravity(m, d, s.q);
  t.J = jacobian(a, d, s.q);
  pinocchio::forwardKinematics(m, d, s.q, s.dq, VectorXd::Zero(m.nv));
  pinocchio::updateFramePlacement(m, d, a.ee);
  t.Jdot_qdot = pinocchio::getFrameClassicalAcceleration(m, d, a.ee, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
  t.position = d.oMf[a.ee].translation();
  t.rotation = d.oMf[a.ee].rotation();
  return t;
}

VectorXd forward_dynamics(const Arm& a, pinocchio::Data& d, const State& s, const VectorXd& tau) {
  return pinocchio::aba(a.model, d, s.q, s.dq, tau);
}

/// p̈ of eq. 3 without J̇: d/dt (J(q) q̇) along q(t) = q ⊕ (t q̇ + t²/2 q̈), q̇(t) = q̇ + t q̈, central
/// differences at t = ±h.
Vector6d task_acceleration_fd(const Arm& a, pinocchio::Data& d, const State& s, const VectorXd& ddq) {
  const double h = 1e-5;
  auto velocity = [&](double t) -> Vector6d {
    const VectorXd v = s.dq + t * ddq;
    const VectorXd q = pinocchio::integrate(a.model, s.q, VectorXd(t * s.dq + 0.5 * t * t * ddq));
    return jacobian(a, d, q) * v;
  };
  return (velocity(h) - velocity(-h)) / (2.0 * h);
}

// ------------------------------------------------------------------ the eq. 4 oracle, from the SVD
struct Pinv {
  double w, lambda2, sigma_min;
  VectorXd nu;
};

Pinv svd_oracle(const mpic::TaskDynamics& t, const Vector6d& u, const mpic::PseudoInverseSettings& ps) {
  Eigen::JacobiSVD<MatrixXd> svd(MatrixXd(t.J), Eigen::ComputeThinU | Eigen::ComputeThinV);
  const VectorXd& sg = svd.singularValues();
  Pinv o;
  o.w = 1.0;  // √det(J Jᵀ) = Π σ_i (J is 6 × n, n ≥ 6)
  for (int i = 0; i < 6; ++i) o.w *= sg[i];
  const double lam = o.w < ps.threshold ? ps.damping * (1.0 - o.w / ps.threshold) : 0.0;
  o.lambda2 = lam * lam;
  o.sigma_min = sg[5];
  VectorXd g(sg.size());
  for (int i = 0; i < sg.size(); ++i) g[i] = sg[i] / (sg[i] * sg[i] + o.lambda2);
  o.nu = svd.matrixV() * g.asDiagonal() * svd.matrixU().transpose() * (u - t.Jdot_qdot);
  return o;
}

Vector6d random6(std::mt19937& rng, double lin, double ang) {
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  Vector6d v;
  for (int i = 0; i < 6; ++i) v[i] = (i < 3 ? lin : ang) * U(rng);
  return v;
}

double rel(const VectorXd& a, const VectorXd& b) { return (a - b).norm() / (1.0 + b.norm()); }

class TorqueLawArm : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (!load(GetParam(), arm_)) GTEST_SKIP() << "model file absent: " << GetParam();
    ASSERT_GE(arm_.model.nv, 6) << GetParam();
  }
  Arm arm_;
};

// ------------------------------------------------------------------ the tests
TEST_P(TorqueLawArm, Eq4IsTheDampedPseudoInverseOfTheSvd) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(41);
  const int n = arm_.model.nv;
  int damped = 0;
  for (int k = 0; k < 40; ++k) {
    const State s = random_state(arm_.model, rng, 1.5);
    const mpic::TaskDynamics t = dynamics(arm_, d, s);
    const Vector6d u = random6(rng, 3.0, 6.0);
    // every third state with a threshold above its manipulability: the damped branch
    mpic::PseudoInverseSettings ps;
    if (k % 3 == 2) {
      ps.threshold = 3.0 * svd_oracle(t, u, ps).w + 1e-6;
      ps.damping = 0.2;
    }
    mpic::TorqueLaw law(n, ps);
    VectorXd nu(n);
    ASSERT_TRUE(law.joint_acceleration(t, u, nu)) << k;
    const Pinv o = svd_oracle(t, u, ps);
    EXPECT_NEAR(law.manipulability(), o.w, 1e-10 * (1.0 + o.w)) << k;
    EXPECT_NEAR(law.damping_squared(), o.lambda2, 1e-12) << k;
    EXPECT_LT(rel(nu, o.nu), 1e-9) << k << " nu " << nu.transpose() << " oracle " << o.nu.transpose();
    if (o.lambda2 > 0.0) ++damped;
  }
  EXPECT_GE(damped, 10);  // the damped branch was exercised
}

TEST_P(TorqueLawArm, Eq2IsRneaAndForwardDynamicsGivesTheCommandedTaskAcceleration) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(42);
  const int n = arm_.model.nv;
  mpic::TorqueLaw law(n);
  int undamped = 0;
  for (int k = 0; k < 40; ++k) {
    const State s = random_state(arm_.model, rng, 1.5);
    const mpic::TaskDynamics t = dynamics(arm_, d, s);
    const Vector6d u = random6(rng, 3.0, 6.0), f = random6(rng, 20.0, 3.0);
    VectorXd nu(n), tau(n);
    ASSERT_TRUE(law.joint_acceleration(t, u, nu));
    law.inverse_dynamics(t, nu, t.nle, f, tau);
    // eq. 2: τ = M ν + C + G + Jᵀ f, by Newton-Euler
    const VectorXd tau_rnea = pinocchio::rnea(arm_.model, d, s.q, s.dq, nu) + t.J.transpose() * f;
    EXPECT_LT(rel(tau, tau_rnea), 1e-9) << k;
    // eq. 1 forward: the plant pushed by f accelerates the joints by ν
    const VectorXd ddq = forward_dynamics(arm_, d, s, tau - t.J.transpose() * f);
    EXPECT_LT(rel(ddq, nu), 1e-7) << k;
    // eq. 3 by finite differences: p̈ = u where J⁺ is undamped (eq. 4)
    const Vector6d pdd = task_acceleration_fd(arm_, d, s, ddq);
    if (law.damping_squared() == 0.0) {
      ++undamped;
      EXPECT_LT((pdd - u).norm(), 1e-5 * (1.0 + u.norm())) << k << " p'' " << pdd.transpose() << " u " << u.transpose();
    } else {  // damped: p̈ = J ν + J̇ q̇ all the same
      EXPECT_LT((pdd - (t.J * nu + t.Jdot_qdot)).norm(), 1e-5 * (1.0 + u.norm())) << k;
    }
  }
  EXPECT_GE(undamped, 30);  // random states are mostly away from the singular set
}

TEST_P(TorqueLawArm, AtRestWithoutTaskAccelerationTheTorqueIsGravity) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(43);
  const int n = arm_.model.nv;
  mpic::TorqueLaw law(n);
  double heaviest = 0.0;
  for (int k = 0; k < 20; ++k) {
    State s = random_state(arm_.model, rng, 0.0);
    s.dq.setZero();
    const mpic::TaskDynamics t = dynamics(arm_, d, s);
    EXPECT_LT(t.Jdot_qdot.norm(), 1e-12);
    VectorXd nu(n), tau(n);
    ASSERT_TRUE(law.joint_acceleration(t, Vector6d::Zero(), nu));
    law.inverse_dynamics(t, nu, t.nle, Vector6d::Zero(), tau);
    const VectorXd g = pinocchio::computeGeneralizedGravity(arm_.model, d, s.q);
    EXPECT_LT(rel(tau, g), 1e-12) << k;
    heaviest = std::max(heaviest, g.norm());
    EXPECT_LT(forward_dynamics(arm_, d, s, tau).norm(), 1e-8) << k;  // it holds still
  }
  EXPECT_GT(heaviest, 1.0);  // the arm has weight: the check is not 0 == 0
}

TEST_P(TorqueLawArm, NullspaceTorqueMovesTheJointsButNotTheTask) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(44);
  std::uniform_real_distribution<double> U(-20.0, 20.0);
  const int n = arm_.model.nv;
  mpic::TorqueLaw law(n);
  for (int k = 0; k < 30; ++k) {
    const State s = random_state(arm_.model, rng, 1.0);
    const mpic::TaskDynamics t = dynamics(arm_, d, s);
    const Vector6d u = random6(rng, 2.0, 4.0);
    VectorXd nu(n), tau(n), tau0(n);
    for (int i = 0; i < n; ++i) tau0[i] = U(rng);
    ASSERT_TRUE(law.joint_acceleration(t, u, nu));
    law.inverse_dynamics(t, nu, t.nle, Vector6d::Zero(), tau);
    VectorXd tau_n = tau;
    ASSERT_TRUE(law.add_nullspace(t, tau0, tau_n));
    const VectorXd ddq = forward_dynamics(arm_, d, s, tau), ddq_n = forward_dynamics(arm_, d, s, tau_n);
    EXPECT_LT((t.J * (ddq_n - ddq)).norm(), 1e-8 * (1.0 + tau0.norm())) << k;  // no task acceleration
    EXPECT_GT((ddq_n - ddq).norm(), 1e-3) << k;                              // but the joints move
    // Nᵀ τ₀ − τ₀ = −Jᵀ y for some y: in the range of Jᵀ
    const VectorXd r = tau_n - tau - tau0;
    const Vector6d y = t.J.transpose().colPivHouseholderQr().solve(r);
    EXPECT_LT((t.J.transpose() * y - r).norm(), 1e-9 * (1.0 + r.norm())) << k;
  }
}

TEST_P(TorqueLawArm, SmallestSingularValueIsAnUpperEstimateThatRepeatedCallsReach) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(45);
  const int n = arm_.model.nv;
  int checked = 0;
  for (int k = 0; k < 20; ++k) {
    mpic::TorqueLaw law(n);
    const State s = random_state(arm_.model, rng, 1.0);
    const mpic::TaskDynamics t = dynamics(arm_, d, s);
    VectorXd nu(n);
    ASSERT_TRUE(law.joint_acceleration(t, Vector6d::Zero(), nu));
    Eigen::JacobiSVD<MatrixXd> svd(MatrixXd(t.J));
    const VectorXd sg = svd.singularValues();
    const double l2 = law.damping_squared();
    double est = 0.0;
    for (int it = 0; it < 60; ++it) {
      est = law.smallest_singular_value();
      EXPECT_GE(est, sg[5] * (1.0 - 1e-9)) << k << " call " << it;  // from above
    }
    // inverse iteration converges like ((σ₆² + λ²) / (σ₅² + λ²))^(3 · 60)
    const double ratio = (sg[5] * sg[5] + l2) / (sg[4] * sg[4] + l2);
    if (std::pow(ratio, 180) < 1e-10) {
      ++checked;
      EXPECT_NEAR(est, sg[5], 1e-6 * (1.0 + sg[5])) << k;
    }
  }
  EXPECT_GE(checked, 10);
}

TEST_P(TorqueLawArm, TheLoopCallsAllocateNothing) {
  pinocchio::Data d(arm_.model);
  std::mt19937 rng(46);
  const int n = arm_.model.nv;
  mpic::TorqueLaw law(n);
  const State s = random_state(arm_.model, rng, 1.0);
  const mpic::TaskDynamics t = dynamics(arm_, d, s);
  const Vector6d u = random6(rng, 2.0, 4.0), f = random6(rng, 10.0, 1.0);
  VectorXd nu(n), tau(n), tau0 = VectorXd::Constant(n, 1.0), tau_last = VectorXd::Zero(n), lim = VectorXd::Constant(n, 5.0);
  long allocs = 0;
  {
    Tracker tr;
    for (int k = 0; k < 10; ++k) {
      law.joint_acceleration(t, u, nu);
      law.inverse_dynamics(t, nu, t.nle, f, tau);
      law.add_nullspace(t, tau0, tau);
      law.smallest_singular_value();
      mpic::torque_lowpass(100.0, 0.001, tau_last, tau);
      mpic::torque_rate_limit(1000.0, 0.001, tau_last, tau);
      mpic::torque_clip(lim, tau);
    }
    allocs = tr.count();
  }
  EXPECT_EQ(allocs, 0);
  EXPECT_TRUE(tau.allFinite());
}

/// A test name from the file name: letters and digits only.
std::string model_name(const ::testing::TestParamInfo<std::string>& info) {
  std::string out = std::to_string(info.index) + "_";
  for (char c : info.param.substr(info.param.find_last_of('/') + 1))
    out += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  return out;
}

INSTANTIATE_TEST_SUITE_P(Models, TorqueLawArm, ::testing::ValuesIn(model_paths()), model_name);

TEST(TorqueLaw, SettingsAreCheckedNamingTheParameter) {
  auto message = [](int n, double damping, double threshold) -> std::string {
    try {
      mpic::TorqueLaw law(n, mpic::PseudoInverseSettings{damping, threshold});
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(message(7, 0.05, 1e-3), "");
  EXPECT_NE(message(0, 0.05, 1e-3).find("n:"), std::string::npos);
  EXPECT_NE(message(7, -0.1, 1e-3).find("pinv.damping"), std::string::npos);
  EXPECT_NE(message(7, NAN, 1e-3).find("pinv.damping"), std::string::npos);
  EXPECT_NE(message(7, 0.05, 0.0).find("pinv.threshold"), std::string::npos);
  EXPECT_NE(message(7, 0.05, INFINITY).find("pinv.threshold"), std::string::npos);
}

TEST(TorqueLaw, SingularJacobianWithoutDampingIsRefusedAndNuUntouched) {
  // a rank-deficient J with λ_max = 0: J Jᵀ is singular, joint_acceleration says so
  mpic::TaskDynamics t(7);
  t.M.setIdentity();
  t.Minv.setIdentity();
  t.J.setZero();
  t.J.block(0, 0, 5, 5).setIdentity();  // row 6 is zero
  mpic::TorqueLaw law(7, mpic::PseudoInverseSettings{0.0, 1e-3});
  VectorXd nu = VectorXd::Constant(7, 3.0);
  EXPECT_FALSE(law.joint_acceleration(t, Vector6d::Ones(), nu));
  EXPECT_EQ(nu, VectorXd::Constant(7, 3.0));
  // with damping the same J is served: ν = J⁺ u of the SVD, finite
  mpic::TorqueLaw damped(7);
  ASSERT_TRUE(damped.joint_acceleration(t, Vector6d::Ones(), nu));
  const Pinv o = svd_oracle(t, Vector6d::Ones(), mpic::PseudoInverseSettings{});
  EXPECT_LT(rel(nu, o.nu), 1e-12);
  EXPECT_EQ(damped.manipulability(), 0.0);
}

TEST(TorqueLaw, OutputStageFollowsItsDefinitions) {
  std::mt19937 rng(47);
  std::uniform_real_distribution<double> U(-50.0, 50.0);
  const int n = 7;
  const double dt = 0.001;
  for (int k = 0; k < 200; ++k) {
    VectorXd tau(n), last(n), lim(n);
    for (int i = 0; i < n; ++i) tau[i] = U(rng), last[i] = U(rng), lim[i] = 1.0 + std::abs(U(rng));
    // low-pass: g τ + (1 − g) τ_last, g = dt / (dt + 1 / (2π f_c))
    const double fc = 1.0 + 4.9 * k;  // below 1 / dt: on
    VectorXd lp = tau;
    mpic::torque_lowpass(fc, dt, last, lp);
    const double g = dt / (dt + 1.0 / (2.0 * M_PI * fc));
    EXPECT_LT((lp - (g * tau + (1.0 - g) * last)).norm(), 1e-12);
    VectorXd off = tau;
    mpic::torque_lowpass(0.0, dt, last, off);
    EXPECT_EQ(off, tau);
    mpic::torque_lowpass(1.0 / dt, dt, last, off);  // at or above the sampling rate: off
    EXPECT_EQ(off, tau);
    // rate limit: |τ − τ_last| ≤ rate dt, clipped entries on the bound, the others unchanged
    const double rate = 5000.0 + 200.0 * k;
    VectorXd rl = tau;
    const bool clipped = mpic::torque_rate_limit(rate, dt, last, rl);
    bool any = false;
    for (int i = 0; i < n; ++i) {
      const double step = tau[i] - last[i];
      if (std::abs(step) > rate * dt) {
        any = true;
        EXPECT_NEAR(rl[i], last[i] + std::copysign(rate * dt, step), 1e-12);
      } else {
        EXPECT_DOUBLE_EQ(rl[i], tau[i]);  // τ_last + (τ − τ_last)
      }
    }
    EXPECT_EQ(clipped, any);
    // clip: ±limits
    VectorXd c = tau;
    const bool cl = mpic::torque_clip(lim, c);
    bool anyc = false;
    for (int i = 0; i < n; ++i) {
      anyc = anyc || std::abs(tau[i]) > lim[i];
      EXPECT_EQ(c[i], std::min(std::max(tau[i], -lim[i]), lim[i]));
    }
    EXPECT_EQ(cl, anyc);
  }
}

}  // namespace
