// Python binding of the arm's robot model (mpic.ArmModel) and the bits of ArmOutput.flags
// (mpic.ArmFlag). Names mirror C++.
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "arm_parts.hpp"

namespace mpic_py {

namespace {

const double kDefaultJointVelocity = mpic::ArmModel::kDefaultJointVelocity;  // [rad/s], for Python

}  // namespace

void bind_arm_model(nb::module_& mod) {
  nb::enum_<mpic::ArmFlag>(mod, "ArmFlag", nb::is_arithmetic(), "Bits of ArmOutput.flags.")
      .value("NONE", mpic::kArmFlagNone)
      .value("JOINT_INVALID", mpic::kArmFlagJointInvalid, "q or dq non-finite or out of range: braking")
      .value("WRENCH_INVALID", mpic::kArmFlagWrenchInvalid, "wrench non-finite or out of range: last valid one held")
      .value("REFERENCE_INVALID", mpic::kArmFlagReferenceInvalid, "reference non-finite: last valid one held")
      .value("MALFORMED", mpic::kArmFlagMalformed, "an input had the wrong shape or type: braking")
      .value("STALE", mpic::kArmFlagStale, "time stamp not after the previous one: braking")
      .value("TIME_GAP", mpic::kArmFlagTimeGap, "time stamp more than max_time_gap after the previous one")
      .value("BRAKE", mpic::kArmFlagBrake, "the braking command was applied")
      .value("BRAKE_REQUESTED", mpic::kArmFlagBrakeRequested, "step(brake=True)")
      .value("COMMAND_NONFINITE", mpic::kArmFlagCommandNonFinite, "the impedance law gave a non-finite u: braking")
      .value("TORQUE_NONFINITE", mpic::kArmFlagTorqueNonFinite, "the torque law gave a non-finite tau: braking")
      .value("SATURATED", mpic::kArmFlagSaturated, "a joint torque was clipped at its limit")
      .value("RATE_LIMITED", mpic::kArmFlagRateLimited, "the torque rate limit clipped a joint")
      .value("SINGULAR", mpic::kArmFlagSingular, "the damped pseudo-inverse was active")
      .value("NO_DYNAMICS", mpic::kArmFlagNoDynamics, "external model without dynamics= : braking")
      .value("JOINT_LIMIT", mpic::kArmFlagJointLimit, "a joint's braking-distance bound held nu back (ArmOutput.limit_joint)")
      .value("JOINT_VELOCITY_LIMIT", mpic::kArmFlagJointVelocityLimit, "a joint's velocity limit held nu back")
      .value("TASK_VELOCITY_LIMIT", mpic::kArmFlagTaskVelocityLimit,
             "IC: the task speed bound (TV1-TV2, task_velocity_filter) held u back")
      .value("COLLISION", mpic::kArmFlagCollision, "a collision was detected in this episode: its reaction (stop or compliant) is active")
      .value("MODEL_MISMATCH", mpic::kArmFlagModelMismatch, "a sustained unexplained joint torque: model mismatch")
      .value("JOINT_LIMIT_ROWS", mpic::kArmFlagJointLimitRows,
             "MPIC: the joint-limit rows (JR1-JR4) shrank the QP's task velocity box");

  // ------------------------------------------------------------------ ArmModel
  nb::class_<mpic::ArmModel>(mod, "ArmModel",
                             "Robot model of the arm controller (Pinocchio C++): URDF or MJCF, an end-effector "
                             "frame, locked (gripper) joints, joint parameters and the tool.")
      .def(nb::init<const std::string&, const std::string&, const std::vector<std::string>&, bool>(), "path"_a,
           "ee_frame"_a, "locked_joints"_a = std::vector<std::string>{}, "lock_off_chain"_a = true,
           "Loads path (.urdf, .xml/.mjcf); locked_joints are held at their neutral value and, with "
           "lock_off_chain (default), so is every joint not on the chain from the root to ee_frame "
           "(e.g. a gripper's fingers); raises ValueError naming the parameter.")
      .def_static("from_serialized", &mpic::ArmModel::from_serialized, "text"_a, "ee_frame"_a,
                  "A model from pinocchio.Model.saveToString() (same Pinocchio version).")
      .def_static("external", &mpic::ArmModel::external, "dof"_a,
                  "A model without kinematics: every step needs dynamics= from the caller.")
      .def_prop_ro("dof", &mpic::ArmModel::dof, "n: joint velocities and torques")
      .def_prop_ro("nq", &mpic::ArmModel::nq, "Pinocchio's configuration size (2 per continuous joint)")
      .def_prop_ro("has_kinematics", &mpic::ArmModel::has_kinematics)
      .def_prop_ro("joint_names", &mpic::ArmModel::joint_names)
      .def_prop_ro("frame_names", &mpic::ArmModel::frame_names)
      .def_prop_ro("ee_frame", &mpic::ArmModel::ee_frame)
      .def("set_ee_frame", &mpic::ArmModel::set_ee_frame, "name"_a)
      .def("add_frame",
           [](mpic::ArmModel& a, const std::string& name, const std::string& parent, nb::handle R, nb::handle p) {
             a.add_frame(name, parent, matrix(R, 3, 3, "R"), vector(p, 3, "p"));
           },
           "name"_a, "parent_frame"_a, "R"_a, "p"_a, "A frame rigidly attached to parent_frame at (R, p) in it.")
      .def_prop_rw("armature", &mpic::ArmModel::armature,
                   [](mpic::ArmModel& a, nb::handle v) { a.set_armature(per_joint(v, a.dof(), "armature")); },
                   "rotor inertia added to diag(M) [kg m^2]")
      .def_prop_rw("damping", &mpic::ArmModel::damping,
                   [](mpic::ArmModel& a, nb::handle v) { a.set_damping(per_joint(v, a.dof(), "damping")); },
                   "viscous joint friction [N m s/rad]")
      .def_prop_rw("coulomb_friction", &mpic::ArmModel::coulomb_friction,
                   [](mpic::ArmModel& a, nb::handle v) {
                     a.set_coulomb_friction(per_joint(v, a.dof(), "coulomb_friction"));
                   },
                   "Coulomb joint friction [N m]")
      .def_prop_rw("torque_limits", &mpic::ArmModel::torque_limits,
                   [](mpic::ArmModel& a, nb::handle v) { a.set_torque_limits(per_joint(v, a.dof(), "torque_limits")); },
                   "|tau| bound [N m] (inf = none)")
      .def_prop_ro("position_lower", &mpic::ArmModel::position_lower, "[rad]")
      .def_prop_ro("position_upper", &mpic::ArmModel::position_upper, "[rad]")
      .def_prop_rw("velocity_limits", &mpic::ArmModel::velocity_limits,
                   [](mpic::ArmModel& a, nb::handle v) { a.set_velocity_limits(per_joint(v, a.dof(), "velocity_limits")); },
                   "|dq| bound [rad/s] (the file's; ArmModel.DEFAULT_JOINT_VELOCITY where it has none; inf = none)")
      .def("set_position_limits",
           [](mpic::ArmModel& a, nb::handle lo, nb::handle hi) {
             a.set_position_limits(per_joint(lo, a.dof(), "position lower"), per_joint(hi, a.dof(), "position upper"));
           },
           "lower"_a, "upper"_a, "Replaces the joint range [rad] (lower < upper; +-inf = none).")
      .def_ro_static("DEFAULT_JOINT_VELOCITY", &kDefaultJointVelocity, "[rad/s] where the file has no velocity limit")
      .def("remove_payload",
           [](mpic::ArmModel& a, double mass, nb::handle com, nb::handle inertia, const std::string& frame) {
             a.remove_payload(mass, vector(com, 3, "com"), matrix(inertia, 3, 3, "inertia"), frame);
           },
           "mass"_a, "com"_a, "inertia"_a, "frame"_a = "",
           "Subtracts a payload (mass [kg], com [m], inertia about the com [kg m^2], in `frame`, default ee) "
           "from the model and declares it as the tool.")
      .def("set_tool",
           [](mpic::ArmModel& a, double mass, nb::handle com) { a.set_tool(mass, vector(com, 3, "com_in_ee")); },
           "mass"_a, "com_in_ee"_a, "A tool the model leaves out: its weight is held while braking.")
      .def_prop_ro("tool_mass", &mpic::ArmModel::tool_mass)
      .def_prop_ro("tool_com", &mpic::ArmModel::tool_com)
      .def_prop_ro("payload_removed", &mpic::ArmModel::payload_removed)
      .def("frame_placement",
           [](const mpic::ArmModel& a, nb::handle q, const std::string& frame) {
             return a.frame_placement(vector(q, a.dof(), "q"), frame);
           },
           "q"_a, "frame"_a = "", "(R, p) of a frame (default ee) in the world at joint angles q.")
      .def("serialize", &mpic::ArmModel::serialize)
      .def("__repr__", [](const mpic::ArmModel& a) {
        return "<mpic.ArmModel dof=" + std::to_string(a.dof()) + " ee_frame='" + a.ee_frame() + "'>";
      });
}

}  // namespace mpic_py
