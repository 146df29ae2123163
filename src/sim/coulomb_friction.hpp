// The tool friction as an explicit Coulomb force on frictionless (condim 1) solver contacts; the
// model and its reasons are in python/mpic/sim/contact.py (CoulombFriction wraps this class).
//
//   F_t = −μ f_n v_t / √(|v_t|² + v_s²)
//
// per contact between an environment geom (contype 0, conaffinity ≠ 0) and a robot geom, f_n the
// solver's normal force of the previous step, v_t the robot body's tangential velocity at the
// contact point, μ by MuJoCo's pair rule (higher priority, else the larger friction). The force
// acts on the robot body as a wrench in xfrc_applied (about its centre of mass), replacing the
// wrench of the previous apply() and keeping every other user's.
//
// Allocation: the constructor; apply() and reset() allocate nothing.
#pragma once

#include <mujoco/mujoco.h>

#include <array>
#include <vector>

namespace mpic::sim {

class CoulombFriction {
 public:
  /// slip_speed: v_s [m/s] > 0 (throws std::invalid_argument otherwise).
  CoulombFriction(const mjModel* m, double slip_speed);
  void apply(const mjModel* m, mjData* d) noexcept;
  /// Takes the friction wrenches of the last apply() out of xfrc_applied.
  void reset(mjData* d) noexcept;
  double slip_speed() const { return vs_; }
  /// Total friction force of the last apply() [N], world axes.
  const std::array<double, 3>& last_force() const { return total_; }

 private:
  double vs_;
  int nbody_;
  std::vector<char> env_;            // per geom: an environment geom
  std::vector<int> prio_, body_, root_;
  std::vector<double> fric_;
  std::vector<std::array<double, 6>> prev_, next_;  // per body: the wrench in xfrc_applied / being built
  std::vector<char> in_prev_, in_next_;
  std::vector<int> prev_list_, next_list_;           // bodies with a wrench, in order of first contact
  std::array<double, 3> total_{0.0, 0.0, 0.0};
};

}  // namespace mpic::sim
