// Python binding of the arm controller's settings (mpic.ArmSettings; every default is C++'s).
#include "arm_parts.hpp"

#include <type_traits>
#include <utility>

namespace mpic_py {

// The getter and setter of a field of one of the settings' parts (s.part.field), bound as a flat
// property: the pair of lambdas every such property spelled out.
#define MPIC_SETTINGS_PART_RW(part, field)                                                      \
  [](const mpic::ArmSettings& s) { return s.part.field; },                                     \
      [](mpic::ArmSettings& s, std::decay_t<decltype(std::declval<mpic::ArmSettings&>().part.field)> v) { \
        s.part.field = v;                                                                       \
      }

void bind_arm_settings(nb::module_& mod) {
  // ------------------------------------------------------------------ ArmSettings (defaults live in C++)
  nb::class_<mpic::ArmSettings>(mod, "ArmSettings", "Settings of the arm controller (every default is C++'s).")
      .def(nb::init<>())
      .def_rw("dt", &mpic::ArmSettings::dt, "control period [s]")
      .def_prop_rw("pinv_damping", MPIC_SETTINGS_PART_RW(pinv, damping), "lambda_max of the damped J^+")
      .def_prop_rw("pinv_threshold", MPIC_SETTINGS_PART_RW(pinv, threshold),
                   "manipulability below which the damping starts")
      .def_rw("compensate_damping", &mpic::ArmSettings::compensate_damping,
              "add D_q (dq + velocity_lead nu_prev), D_q = the model's damping")
      .def_rw("velocity_lead", &mpic::ArmSettings::velocity_lead, "[s]")
      .def_rw("compensate_coulomb", &mpic::ArmSettings::compensate_coulomb,
              "add F_c tanh(dq / friction_velocity), F_c = the model's Coulomb friction")
      .def_rw("friction_velocity", &mpic::ArmSettings::friction_velocity, "[rad/s]")
      .def_rw("robot_adds_gravity", &mpic::ArmSettings::robot_adds_gravity, "the robot adds G itself (Franka)")
      .def_rw("velocity_cutoff", &mpic::ArmSettings::velocity_cutoff,
              "[Hz] > 0: dq estimated from q (first-order filtered derivative); 0: dq as given")
      .def_rw("torque_cutoff", &mpic::ArmSettings::torque_cutoff, "[Hz] libfranka-style torque low-pass; 0 = off")
      .def_rw("max_torque_rate", &mpic::ArmSettings::max_torque_rate, "[N m/s]; inf = off")
      .def_rw("brake_time_constant", &mpic::ArmSettings::brake_time_constant, "[s]")
      .def_rw("max_time_gap", &mpic::ArmSettings::max_time_gap, "[s]; 0 = auto (5 dt), inf = off")
      .def_rw("max_abs_input", &mpic::ArmSettings::max_abs_input, "plausibility bound on every input entry")
      .def_rw("observer_gain", &mpic::ArmSettings::observer_gain,
              "[1/s] K_O of the generalized-momentum observer of the external joint torque; 0 = off")
      .def_prop_rw("collision_detection", MPIC_SETTINGS_PART_RW(detection, collision), "collision detection (CD3) on the observer's unexplained torque; needs observer_gain > 0")
      .def_prop_rw("collision_compliant", MPIC_SETTINGS_PART_RW(detection, collision_compliant), "reaction to a collision: False = stop (the braking path, default), True = compliant (zero stiffness, gravity held)")
      .def_prop_rw("collision_fraction", MPIC_SETTINGS_PART_RW(detection, collision_fraction), "collision threshold per joint = collision_fraction x its torque limit, clamped to [collision_min, collision_max]")
      .def_prop_rw("collision_min", MPIC_SETTINGS_PART_RW(detection, collision_min), "[N m] smallest collision threshold")
      .def_prop_rw("collision_max", MPIC_SETTINGS_PART_RW(detection, collision_max), "[N m] largest collision threshold (and that of a joint without a torque limit)")
      .def_prop_rw("compliant_damping", MPIC_SETTINGS_PART_RW(detection, compliant_damping), "[N m s/rad] joint damping of the compliant reaction")
      .def_prop_rw("mismatch_detection", MPIC_SETTINGS_PART_RW(detection, mismatch), "model-mismatch detection (CD4) on")
      .def_prop_rw("mismatch_stop", MPIC_SETTINGS_PART_RW(detection, mismatch_stop), "reaction to a model mismatch: False = keep running and flag (default), True = stop")
      .def_prop_rw("mismatch_fraction", MPIC_SETTINGS_PART_RW(detection, mismatch_fraction), "mismatch threshold per joint = mismatch_fraction x its torque limit, clamped to [mismatch_min, mismatch_max]")
      .def_prop_rw("mismatch_min", MPIC_SETTINGS_PART_RW(detection, mismatch_min), "[N m]")
      .def_prop_rw("mismatch_max", MPIC_SETTINGS_PART_RW(detection, mismatch_max), "[N m]")
      .def_prop_rw("mismatch_time", MPIC_SETTINGS_PART_RW(detection, mismatch_time), "[s] how long the slow residual must stay above its threshold")
      .def_prop_rw("detection_baseline_time", MPIC_SETTINGS_PART_RW(detection, baseline_time), "[s] time constant of the slow part (baseline) of the residual")
      .def_prop_rw("detection_warmup_time", MPIC_SETTINGS_PART_RW(detection, warmup_time), "[s] after a (re)start of the observer: no detection")
      .def_prop_rw("joint_limits", MPIC_SETTINGS_PART_RW(joint_limits, enabled),
                   "the joint-limit rows (JL1-JL3, docs/theory.md) on; False = the model's limits are ignored")
      .def_prop_rw("joint_position_margin", MPIC_SETTINGS_PART_RW(joint_limits, position_margin),
                   "[rad] the joint range is shrunk by this on each side")
      .def_prop_rw("joint_velocity_margin", MPIC_SETTINGS_PART_RW(joint_limits, velocity_margin),
                   "[-] fraction of the velocity limit kept in reserve")
      .def_prop_rw("joint_brake_acceleration",
                   MPIC_SETTINGS_PART_RW(joint_limits, brake_acceleration),
                   "[rad/s^2] deceleration of the braking-distance bound")
      .def_prop_rw("joint_correction_acceleration",
                   MPIC_SETTINGS_PART_RW(joint_limits, correction_acceleration),
                   "[rad/s^2] the most the rows ask of a joint above its bound")
      .def_prop_rw("joint_regularization", MPIC_SETTINGS_PART_RW(joint_limits, regularization),
                   "rho of the filter QP (JL3)")
      .def_prop_rw("singular_value_threshold",
                   MPIC_SETTINGS_PART_RW(joint_limits, singular_value_threshold),
                   "[m] below this sigma_min of J: the singular zone (damped least squares, hidden motion damped); 0 = off")
      .def_prop_rw("singular_damping_time",
                   MPIC_SETTINGS_PART_RW(joint_limits, singular_damping_time),
                   "[s] time constant of the damping of the joint motion in the singular zone")
      .def_prop_rw("singular_acceleration",
                   MPIC_SETTINGS_PART_RW(joint_limits, singular_acceleration),
                   "[rad/s^2] A_s: |nu_i| <= A_s in the singular zone (its least squares' box); >= joint_correction_acceleration")
      .def_prop_rw("joint_limit_rows", MPIC_SETTINGS_PART_RW(joint_limits, qp_rows),
                   "MPIC: the joint bounds also as rows of the QP's task velocity box (JR1-JR4, docs/theory.md)")
      .def_prop_rw("joint_limit_filter", MPIC_SETTINGS_PART_RW(joint_limits, filter),
                   "the joint-limit filter (JL3) applied; False = the rows and the singular zone only (tests)")
      .def_prop_rw("joint_row_damping", MPIC_SETTINGS_PART_RW(joint_limits, row_damping),
                   "[m] lambda of the rows' damped pseudo-inverse")
      .def_rw("task_velocity_filter", &mpic::ArmSettings::task_velocity_filter,
              "IC: keep the task speed bound (ArmController.task_velocity_limits) as a safety filter (TV1-TV2)")
      .def_rw("task_correction_acceleration", &mpic::ArmSettings::task_correction_acceleration,
              "[m/s^2, rad/s^2] how hard an axis beyond its speed bound is slowed (TV1)")
      .def("validate", &mpic::ArmSettings::validate);
}

#undef MPIC_SETTINGS_PART_RW

}  // namespace mpic_py
