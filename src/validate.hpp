// Internal helpers for setup-time validation with indexed messages.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace mpic::detail {

[[noreturn]] inline void fail(const std::string& msg) { throw std::invalid_argument(msg); }

/// The order of a measurement time t after the last accepted one (NaN t or last: not checked).
enum class TimeOrder { kInOrder, kBackwards, kGap };
/// kBackwards when t is not after `last` (stale or reordered data), kGap when it is more than
/// max_gap [s] after it (a gap in the stream), else kInOrder.
inline TimeOrder time_order(double t, double last, double max_gap) noexcept {
  if (!std::isfinite(t) || !std::isfinite(last)) return TimeOrder::kInOrder;
  if (!(t > last)) return TimeOrder::kBackwards;
  return t - last > max_gap ? TimeOrder::kGap : TimeOrder::kInOrder;
}

inline std::string num(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

inline void check_size(const std::string& name, Eigen::Index got, Eigen::Index want) {
  if (got != want) fail(name + ": wrong size, expected " + std::to_string(want) + ", got " + std::to_string(got));
}

// const char* overloads: no std::string is built unless the check fails (allocation-free
// validation in online calls such as MPIC::set_limits)
inline void check_size(const char* name, Eigen::Index got, Eigen::Index want) {
  if (got != want) check_size(std::string(name), got, want);
}

inline void check_finite(const std::string& name, const Eigen::MatrixXd& a) {
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j)
      if (!std::isfinite(a(i, j))) {
        std::string idx = a.cols() == 1 ? "[" + std::to_string(i) + "]"
                                        : "[" + std::to_string(i) + "," + std::to_string(j) + "]";
        fail(name + idx + ": must be finite, got " + num(a(i, j)));
      }
}

inline void check_no_nan(const std::string& name, const Eigen::VectorXd& a) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (std::isnan(a[i])) fail(name + "[" + std::to_string(i) + "]: must not be NaN");
}
inline void check_no_nan(const char* name, const Eigen::VectorXd& a) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (std::isnan(a[i])) check_no_nan(std::string(name), a);
}

/// Square, finite, symmetric (relative 1e-9) and positive definite.
inline void check_spd(const std::string& name, const Eigen::MatrixXd& a) {
  if (a.rows() != a.cols())
    fail(name + ": must be square, got " + std::to_string(a.rows()) + "x" + std::to_string(a.cols()));
  check_finite(name, a);
  const double scale = std::max(1.0, a.cwiseAbs().maxCoeff());
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = i + 1; j < a.cols(); ++j)
      if (std::abs(a(i, j) - a(j, i)) > 1e-9 * scale)
        fail(name + "[" + std::to_string(i) + "," + std::to_string(j) + "]: not symmetric, " + num(a(i, j)) +
             " vs " + num(a(j, i)));
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(a, Eigen::EigenvaluesOnly);
  const double lmin = es.eigenvalues()(0);
  if (!(lmin > 0.0)) fail(name + ": not positive definite (smallest eigenvalue " + num(lmin) + ")");
}

}  // namespace mpic::detail
