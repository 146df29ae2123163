// Setup-time validation: every bad parameter throws std::invalid_argument naming it.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "common.hpp"

namespace {

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

void expect_contains(const std::string& msg, const std::string& part) {
  EXPECT_NE(msg.find(part), std::string::npos) << "message '" << msg << "' lacks '" << part << "'";
}

}  // namespace

TEST(Validation, ImpedanceDiagonal) {
  Eigen::VectorXd M(3), D(3), K(3);
  M << 1, -2, 1;
  D << 1, 1, 1;
  K << 1, 1, 1;
  expect_contains(error_of([&] { mpic::Impedance::diagonal(M, D, K); }), "mass[1]");
  M << 1, 1, 1;
  D << 1, 1, std::nan("");
  expect_contains(error_of([&] { mpic::Impedance::diagonal(M, D, K); }), "damping[2]: must be finite");
  Eigen::VectorXd K2(2);
  K2 << 1, 1;
  D << 1, 1, 1;
  expect_contains(error_of([&] { mpic::Impedance::diagonal(M, D, K2); }), "stiffness: wrong size");
  Eigen::VectorXd M7 = Eigen::VectorXd::Ones(7);
  expect_contains(error_of([&] { mpic::Impedance::diagonal(M7, M7, M7); }), "1..6");
}

TEST(Validation, ImpedanceMatrix) {
  Eigen::MatrixXd M = Eigen::MatrixXd::Identity(2, 2), D = M, K = M;
  K(0, 1) = 0.5;  // not symmetric
  expect_contains(error_of([&] { mpic::Impedance(M, D, K); }), "stiffness[0,1]: not symmetric");
  K = M;
  D(1, 1) = -1.0;
  expect_contains(error_of([&] { mpic::Impedance(M, D, K); }), "damping: not positive definite");
}

TEST(Validation, LimitsAndSettings) {
  auto imp = mpic_test::paper_impedance();
  mpic::Limits L(6);
  L.position_min[2] = 1.0;
  L.position_max[2] = 0.0;
  expect_contains(error_of([&] { mpic::MPIC(imp, L); }), "limits.position_min[2]: min > max");
  mpic::Limits L2(6);
  L2.velocity_max[4] = std::nan("");
  expect_contains(error_of([&] { mpic::MPIC(imp, L2); }), "limits.velocity_max[4]: must not be NaN");
  mpic::Limits L3(3);
  expect_contains(error_of([&] { mpic::MPIC(imp, L3); }), "wrong size");
  mpic::MpicSettings s;
  s.dt = 0.0;
  expect_contains(error_of([&] { mpic::MPIC(imp, mpic::Limits(6), s); }), "dt: must be > 0");
  s.dt = 0.002;
  s.horizon = 0;
  expect_contains(error_of([&] { mpic::MPIC(imp, mpic::Limits(6), s); }), "horizon: must be >= 1");
  s.horizon = 5;
  s.weight = -Eigen::MatrixXd::Identity(6, 6);
  expect_contains(error_of([&] { mpic::MPIC(imp, mpic::Limits(6), s); }), "weight: not positive definite");
}

// Why new limits need a new problem (detail::limits_change_reason, asked by MPIC::set_limits):
// each field of kLimitFields that bounds rows, turned finite on one axis, is named with its
// index; a soft flag of kLimitFlags that flips is named; equal patterns give "".
#include "mpc/rows/row_family.hpp"

TEST(Validation, LimitsChangeReasonNamesTheField) {
  const mpic::Limits none(3);
  EXPECT_EQ(mpic::detail::limits_change_reason(none, none), "");
  for (const mpic::LimitField& f : mpic::kLimitFields) {
    if (f.rule == mpic::LimitRule::kPositive) continue;  // force_max shapes the reference: no rows
    mpic::Limits next(3);
    (next.*f.member)[1] = f.rule == mpic::LimitRule::kMin ? -0.5 : 0.5;
    expect_contains(mpic::detail::limits_change_reason(none, next), std::string(f.name) + "[1] turns finite");
    mpic::Limits other = next;
    (other.*f.member)[1] *= 2.0;  // new values, the same rows
    EXPECT_EQ(mpic::detail::limits_change_reason(next, other), "") << f.name;
  }
  for (const mpic::LimitFlag& f : mpic::kLimitFlags) {
    mpic::Limits next(3);
    next.*f.member = !(next.*f.member);
    EXPECT_EQ(mpic::detail::limits_change_reason(none, next), std::string(f.name) + " changes");
  }
}
