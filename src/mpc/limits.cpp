#include "mpic/mpc/limits.hpp"

#include "validate.hpp"

namespace mpic {

Limits::Limits(int m) {
  if (m < 1 || m > 6) detail::fail("Limits: task dimension m must be in 1..6, got " + std::to_string(m));
  const Eigen::VectorXd lo = Eigen::VectorXd::Constant(m, -kInf), hi = Eigen::VectorXd::Constant(m, kInf);
  position_min = velocity_min = acceleration_min = delta_u_min = lo;
  position_max = velocity_max = acceleration_max = delta_u_max = hi;
  force_max = hi;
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

void Limits::validate(int m) const {
  // (no std::string is built unless a check fails: set_limits validates in the control loop)
  const std::pair<const char*, const Eigen::VectorXd*> lo[4] = {{"limits.position_min", &position_min},
                                                                  {"limits.velocity_min", &velocity_min},
                                                                  {"limits.acceleration_min", &acceleration_min},
                                                                  {"limits.delta_u_min", &delta_u_min}};
  const std::pair<const char*, const Eigen::VectorXd*> hi[4] = {{"limits.position_max", &position_max},
                                                                  {"limits.velocity_max", &velocity_max},
                                                                  {"limits.acceleration_max", &acceleration_max},
                                                                  {"limits.delta_u_max", &delta_u_max}};
  for (int k = 0; k < 4; ++k) {
    detail::check_size(lo[k].first, lo[k].second->size(), m);
    detail::check_size(hi[k].first, hi[k].second->size(), m);
    detail::check_no_nan(lo[k].first, *lo[k].second);
    detail::check_no_nan(hi[k].first, *hi[k].second);
    for (int i = 0; i < m; ++i) {
      const double a = (*lo[k].second)[i], b = (*hi[k].second)[i];
      if (a > b)
        detail::fail(std::string(lo[k].first) + "[" + std::to_string(i) + "]: min > max (" +
                     detail::num(a) + " > " + detail::num(b) + ")");
      if (a == kInf) detail::fail(std::string(lo[k].first) + "[" + std::to_string(i) + "]: must not be +inf");
      if (b == -kInf) detail::fail(std::string(hi[k].first) + "[" + std::to_string(i) + "]: must not be -inf");
    }
  }
  detail::check_size("limits.force_max", force_max.size(), m);
  for (int i = 0; i < m; ++i)
    if (!(force_max[i] > 0.0))
      detail::fail("limits.force_max[" + std::to_string(i) + "]: must be > 0 (or +inf for none), got " + detail::num(force_max[i]));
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
  // A Δu box that excludes zero would forbid holding the input.
  for (int i = 0; i < m; ++i)
    if (delta_u_min[i] > 0.0 || delta_u_max[i] < 0.0)
      detail::fail("limits.delta_u_min/max[" + std::to_string(i) + "]: the Δu box must contain 0, got [" +
                   detail::num(delta_u_min[i]) + ", " + detail::num(delta_u_max[i]) + "]");
}

}  // namespace mpic
