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
  /// Some field of kLimitFields has a finite entry, or there are direction rows.
  bool any() const;

  /// Throws std::invalid_argument (parameter, index, value, reason) on a size mismatch with
  /// m, NaN, min > max or another breach of a field's LimitRule / LimitZero (kLimitFields).
  void validate(int m) const;
};

inline constexpr double kInf = std::numeric_limits<double>::infinity();

/// How a vector field of Limits is checked (Limits::validate), entry by entry.
enum class LimitRule : unsigned char {
  kMin,       ///< lower side of a box whose upper side is the next table entry: finite or −inf, ≤ the max
  kMax,       ///< upper side of the box of the entry before it: finite or +inf
  kPositive,  ///< a one-sided bound: > 0, +inf for none
};

/// Where 0 must lie in a box (its kMin entry says; kPositive fields: kAny).
enum class LimitZero : unsigned char {
  kAny,       ///< a box on a pose: anywhere (a task file's `position_frame: start` moves it with p0)
  kExpected,  ///< a box on a rate that should hold 0 (holding still): a task file asks min < 0 < max,
              ///< the core accepts any box (one without 0 forces motion, a choice made in code)
  kRequired,  ///< the core rejects a box without 0 (Δu: holding the input must stay feasible)
};

/// One per-axis vector field of Limits: its name (the Python attribute and the task-file key),
/// member, unit, check and meaning. The validation, the binding's properties, the task file's
/// `limits:` section and its builder all read kLimitFields; a new field is a member above and a
/// row here.
struct LimitField {
  const char* name;
  Eigen::VectorXd Limits::*member;
  const char* unit;    ///< of each entry (ASCII)
  LimitRule rule;
  LimitZero zero;
  const char* symbol;  ///< the bounded quantity, for messages ("Δu")
  const char* help;    ///< what it bounds (the Python docstring after "[unit] ")
};

inline constexpr LimitField kLimitFields[] = {
    {"position_min", &Limits::position_min, "m", LimitRule::kMin, LimitZero::kAny, "p", "lower bound on predicted p"},
    {"position_max", &Limits::position_max, "m", LimitRule::kMax, LimitZero::kAny, "p", "upper bound on predicted p"},
    {"velocity_min", &Limits::velocity_min, "m/s", LimitRule::kMin, LimitZero::kExpected, "ṗ",
     "lower bound on predicted pdot"},
    {"velocity_max", &Limits::velocity_max, "m/s", LimitRule::kMax, LimitZero::kExpected, "ṗ",
     "upper bound on predicted pdot"},
    {"acceleration_min", &Limits::acceleration_min, "m/s^2", LimitRule::kMin, LimitZero::kExpected, "u",
     "lower bound on u"},
    {"acceleration_max", &Limits::acceleration_max, "m/s^2", LimitRule::kMax, LimitZero::kExpected, "u",
     "upper bound on u"},
    {"delta_u_min", &Limits::delta_u_min, "m/s^2", LimitRule::kMin, LimitZero::kRequired, "Δu",
     "lower bound on delta_u per step"},
    {"delta_u_max", &Limits::delta_u_max, "m/s^2", LimitRule::kMax, LimitZero::kRequired, "Δu",
     "upper bound on delta_u per step"},
    {"force_max", &Limits::force_max, "N", LimitRule::kPositive, LimitZero::kAny, "|K_v (p_r - p)|",
     "bound on the spring force |K_v (p_r - p)| per axis (+inf = none); shapes the reference, see README"},
};
inline constexpr int kLimitFieldCount = static_cast<int>(sizeof(kLimitFields) / sizeof(kLimitFields[0]));

/// The entry of kLimitFields of a member (nullptr for none).
constexpr const LimitField* limit_field(Eigen::VectorXd Limits::*member) {
  for (const LimitField& f : kLimitFields)
    if (f.member == member) return &f;
  return nullptr;
}

/// One on/off field of Limits (a soft flag), as kLimitFields for the binding and the task file.
struct LimitFlag {
  const char* name;
  bool Limits::*member;
  const char* help;
};

inline constexpr LimitFlag kLimitFlags[] = {
    {"soft_position", &Limits::soft_position, "soft (exact-penalty slack, default) or hard position bounds"},
    {"soft_velocity", &Limits::soft_velocity, "soft (default) or hard velocity and direction bounds"},
};

/// The name of a flag of kLimitFlags ("" for none).
constexpr const char* limit_flag_name(bool Limits::*member) {
  for (const LimitFlag& f : kLimitFlags)
    if (f.member == member) return f.name;
  return "";
}

}  // namespace mpic
