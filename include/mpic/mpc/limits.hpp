// mpic: box limits of paper eq. 25 on predicted position, velocity, acceleration and Δu.
#pragma once

#include <Eigen/Dense>
#include <limits>

namespace mpic {

/// Per-axis bounds, each a length-m vector; ±infinity means "no bound" on that side.
/// Position/velocity bounds act on the predicted states x_1..x_H, acceleration bounds on
/// u_0..u_{H-1} and Δu bounds on Δu_0..Δu_{H-1}. Acceleration and Δu bounds are always hard;
/// position and velocity bounds are soft (exact-penalty slack) unless declared hard.
struct Limits {
  explicit Limits(int m = 1);

  int dim() const { return static_cast<int>(position_min.size()); }

  Eigen::VectorXd position_min, position_max;          // [m] (or [rad] for orientation axes)
  Eigen::VectorXd velocity_min, velocity_max;          // [m/s]
  Eigen::VectorXd acceleration_min, acceleration_max;  // [m/s²]
  Eigen::VectorXd delta_u_min, delta_u_max;            // [m/s²] per control step
  bool soft_position = true;  ///< soft (default) or hard position bounds
  bool soft_velocity = true;  ///< soft (default) or hard velocity (and direction) bounds

  /// Speed along directions: row j gives dⱼᵀ ṗ_k ≤ velocity_direction_max[j] on the predicted
  /// velocities (r × m and r; empty by default). A polytope of such rows bounds the speed norm.
  Eigen::MatrixXd velocity_directions;     // [-] (rows need not be unit)
  Eigen::VectorXd velocity_direction_max;  // [m/s] along each row's direction (times its norm)
  /// Interaction-force limit |[K_v (p_r − p)]_i| ≤ force_max[i] (+inf = none): how hard the
  /// impedance spring may push into an obstacle or a person. It shapes the reference before the
  /// QP (see MPIC::update): where the spring force of a stage's reference would exceed the
  /// bound, that reference is moved to the point at which the spring force equals the bound,
  /// and its velocity and acceleration on that axis are set to zero.
  Eigen::VectorXd force_max;               // [N]
  void set_velocity_directions(const Eigen::MatrixXd& directions, const Eigen::VectorXd& max_speed);

  /// Jerk convenience: sets the Δu box to dt·[jerk_min, jerk_max] (jerk in [m/s³]).
  void set_jerk(const Eigen::VectorXd& jerk_min, const Eigen::VectorXd& jerk_max, double dt);

  bool has_position() const;
  bool has_velocity() const;
  bool has_acceleration() const;
  bool has_delta_u() const;
  bool has_velocity_directions() const { return velocity_directions.rows() > 0; }
  bool has_force() const;
  bool any() const {
    return has_position() || has_velocity() || has_acceleration() || has_delta_u() || has_velocity_directions() ||
           has_force();
  }

  /// Throws std::invalid_argument (parameter, index, value, reason) on a size mismatch with
  /// m, NaN, or min > max.
  void validate(int m) const;
};

inline constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace mpic
