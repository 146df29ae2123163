#include "mpic/mpc/limits.hpp"

#include <cstring>

#include "validate.hpp"

namespace mpic {

Limits::Limits(int m) {
  if (m < 1 || m > 6) detail::fail("Limits: task dimension m must be in 1..6, got " + std::to_string(m));
  for (const LimitField& f : kLimitFields)  // no bound: −inf below, +inf above
    this->*f.member = Eigen::VectorXd::Constant(m, f.rule == LimitRule::kMin ? -kInf : kInf);
  velocity_directions.resize(0, m);
  velocity_direction_max.resize(0);
}

void Limits::set_velocity_directions(const Eigen::MatrixXd& directions, const Eigen::VectorXd& max_speed) {
  if (directions.rows() != max_speed.size())
    detail::fail("limits.velocity_direction_max: expected " + std::to_string(directions.rows()) + " entries (one per direction), got " +
                 std::to_string(max_speed.size()));
  velocity_directions = directions;
  velocity_direction_max = max_speed;
}

bool Limits::has_force() const { return force_max.array().isFinite().any(); }

void Limits::set_jerk(const Eigen::VectorXd& jerk_min, const Eigen::VectorXd& jerk_max, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) detail::fail("dt: must be > 0, got " + detail::num(dt));
  delta_u_min = jerk_min * dt;  // Δu = jerk · dt
  delta_u_max = jerk_max * dt;
}

static bool finite_any(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi) {
  return lo.array().isFinite().any() || hi.array().isFinite().any();
}
bool Limits::has_position() const { return finite_any(position_min, position_max); }
bool Limits::has_velocity() const { return finite_any(velocity_min, velocity_max); }
bool Limits::has_acceleration() const { return finite_any(acceleration_min, acceleration_max); }
bool Limits::has_delta_u() const { return finite_any(delta_u_min, delta_u_max); }
bool Limits::any() const {
  for (const LimitField& f : kLimitFields)
    if ((this->*f.member).array().isFinite().any()) return true;
  return has_velocity_directions();
}

// Every kMin entry "<x>_min" is followed by its kMax "<x>_max"; a kPositive entry stands alone.
static constexpr bool same_box(const char* lo, const char* hi) {
  int n = 0;
  while (lo[n] != '\0' && lo[n] == hi[n]) ++n;
  // the common prefix ends in "_m": then "in" and "ax"
  return n >= 3 && lo[n - 2] == '_' && lo[n - 1] == 'm' && lo[n] == 'i' && lo[n + 1] == 'n' && lo[n + 2] == '\0' &&
         hi[n] == 'a' && hi[n + 1] == 'x' && hi[n + 2] == '\0';
}
static constexpr bool table_pairs_boxes() {
  for (int k = 0; k < kLimitFieldCount; ++k) {
    const LimitRule r = kLimitFields[k].rule;
    if (r == LimitRule::kMin && (k + 1 == kLimitFieldCount || kLimitFields[k + 1].rule != LimitRule::kMax ||
                                 !same_box(kLimitFields[k].name, kLimitFields[k + 1].name)))
      return false;
    if (r == LimitRule::kMax && (k == 0 || kLimitFields[k - 1].rule != LimitRule::kMin)) return false;
  }
  return true;
}
static_assert(table_pairs_boxes(), "kLimitFields: a kMin entry \"x_min\" must be followed by its kMax \"x_max\"");

// "limits.<name>[i]" (built only when a check fails)
static std::string at(const LimitField& f, Eigen::Index i) {
  return std::string("limits.") + f.name + "[" + std::to_string(i) + "]";
}

void Limits::validate(int m) const {
  // (no std::string is built unless a check fails: set_limits validates in the control loop)
  for (int k = 0; k < kLimitFieldCount; ++k) {  // the boxes: sizes, NaN, min ≤ max, no wrong infinity
    const LimitField& lf = kLimitFields[k];
    if (lf.rule != LimitRule::kMin) continue;
    const LimitField& hf = kLimitFields[k + 1];
    const Eigen::VectorXd& lo = this->*lf.member;
    const Eigen::VectorXd& hi = this->*hf.member;
    if (lo.size() != m) detail::check_size(std::string("limits.") + lf.name, lo.size(), m);
    if (hi.size() != m) detail::check_size(std::string("limits.") + hf.name, hi.size(), m);
    for (const LimitField* f : {&lf, &hf})
      for (int i = 0; i < m; ++i)
        if (std::isnan((this->*f->member)[i])) detail::fail(at(*f, i) + ": must not be NaN");
    for (int i = 0; i < m; ++i) {
      const double a = lo[i], b = hi[i];
      if (a > b) detail::fail(at(lf, i) + ": min > max (" + detail::num(a) + " > " + detail::num(b) + ")");
      if (a == kInf) detail::fail(at(lf, i) + ": must not be +inf");
      if (b == -kInf) detail::fail(at(hf, i) + ": must not be -inf");
    }
  }
  for (const LimitField& f : kLimitFields) {  // the one-sided bounds
    if (f.rule != LimitRule::kPositive) continue;
    const Eigen::VectorXd& v = this->*f.member;
    if (v.size() != m) detail::check_size(std::string("limits.") + f.name, v.size(), m);
    for (int i = 0; i < m; ++i)
      if (!(v[i] > 0.0)) detail::fail(at(f, i) + ": must be > 0 (or +inf for none), got " + detail::num(v[i]));
  }
  if (velocity_directions.rows() > 0 && velocity_directions.cols() != m)
    detail::fail("limits.velocity_directions: expected " + std::to_string(m) + " columns, got " +
                 std::to_string(velocity_directions.cols()));
  detail::check_size("limits.velocity_direction_max", velocity_direction_max.size(), velocity_directions.rows());
  for (Eigen::Index j = 0; j < velocity_directions.rows(); ++j) {
    auto idx = [j] { return "[" + std::to_string(j) + "]"; };
    if (!velocity_directions.row(j).allFinite() || !(velocity_directions.row(j).norm() > 0.0))
      detail::fail("limits.velocity_directions" + idx() + ": must be finite and nonzero");
    if (!(velocity_direction_max[j] >= 0.0) || !std::isfinite(velocity_direction_max[j]))
      detail::fail("limits.velocity_direction_max" + idx() + ": must be finite and >= 0, got " +
                   detail::num(velocity_direction_max[j]));
  }
  // A Δu box that excludes zero would forbid holding the input (LimitZero::kRequired).
  for (int k = 0; k < kLimitFieldCount; ++k) {
    const LimitField& lf = kLimitFields[k];
    if (lf.rule != LimitRule::kMin || lf.zero != LimitZero::kRequired) continue;
    const Eigen::VectorXd& lo = this->*lf.member;
    const Eigen::VectorXd& hi = this->*kLimitFields[k + 1].member;
    for (int i = 0; i < m; ++i)
      if (lo[i] > 0.0 || hi[i] < 0.0) {
        const std::string base(lf.name, std::strlen(lf.name) - 4);  // "delta_u" of "delta_u_min"
        detail::fail("limits." + base + "_min/max[" + std::to_string(i) + "]: the " + lf.symbol +
                     " box must contain 0, got [" + detail::num(lo[i]) + ", " + detail::num(hi[i]) + "]");
      }
  }
}

}  // namespace mpic
