// Python binding of the arm controller (mpic::ArmModel, mpic::ArmController). Names mirror C++.
// step() never raises: an input that cannot be converted or has the wrong shape marks the step
// input malformed, and the controller answers with its braking command and a status.
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <mpic/arm_controller.hpp>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "common.hpp"
#include "py_arm.hpp"

namespace mpic_py {

namespace {

const double kDefaultJointVelocity = mpic::ArmModel::kDefaultJointVelocity;  // [rad/s], for Python

enum class Shape { kVector, kMatrix, kRows };

/// Copies a float64 array into dst (row-major rows × cols) without raising; false when h is not
/// such an array. kVector: 1-D of length rows; kMatrix: (rows, cols); kRows: (rows, cols) or (cols,)
/// broadcast to every row. Fast path: a C-contiguous float64 ndarray.
bool fill(nb::handle h, double* dst, std::size_t rows, std::size_t cols, Shape shape) {
  // a flat list or tuple of numbers (e.g. a robot state's std::array): read without numpy
  if (PyList_Check(h.ptr()) || PyTuple_Check(h.ptr())) {
    PyObject* seq = h.ptr();
    const std::size_t len = static_cast<std::size_t>(PySequence_Fast_GET_SIZE(seq));
    const bool flat = len == 0 || PyFloat_Check(PySequence_Fast_GET_ITEM(seq, 0)) ||
                      PyLong_Check(PySequence_Fast_GET_ITEM(seq, 0));
    if (flat) {
      const std::size_t n = shape == Shape::kVector ? rows : cols;
      if (len != n || (shape == Shape::kMatrix)) return false;
      PyObject** items = PySequence_Fast_ITEMS(seq);
      for (std::size_t i = 0; i < n; ++i) {
        const double x = PyFloat_AsDouble(items[i]);
        if (x == -1.0 && PyErr_Occurred()) {
          PyErr_Clear();
          return false;
        }
        dst[i] = x;
      }
      if (shape == Shape::kRows)
        for (std::size_t k = 1; k < rows; ++k) std::memcpy(dst + k * cols, dst, sizeof(double) * cols);
      return true;
    }
  }
  Arr a;
  nb::object keep;
  if (!nb::try_cast(h, a, false)) {
    try {
      keep = nb::module_::import_("numpy").attr("ascontiguousarray")(h, "dtype"_a = "float64");
    } catch (nb::python_error&) {
      return false;
    }
    if (!nb::try_cast(keep, a, false)) return false;
  }
  const std::size_t n = rows * cols;
  if (shape == Shape::kVector) {
    if (a.ndim() != 1 || a.shape(0) != n) return false;
    std::memcpy(dst, a.data(), sizeof(double) * n);
    return true;
  }
  if (shape == Shape::kRows && a.ndim() == 1 && a.shape(0) == cols) {
    for (std::size_t k = 0; k < rows; ++k) std::memcpy(dst + k * cols, a.data(), sizeof(double) * cols);
    return true;
  }
  if (a.ndim() != 2 || a.shape(0) != rows || a.shape(1) != cols) return false;
  std::memcpy(dst, a.data(), sizeof(double) * n);
  return true;
}

bool fill_vector(nb::handle h, Eigen::VectorXd& v) { return fill(h, v.data(), v.size(), 1, Shape::kVector); }
bool fill_rows(nb::handle h, RowMatrixXd& m) { return fill(h, m.data(), m.rows(), m.cols(), Shape::kRows); }

/// A column-major Eigen matrix from a (rows, cols) array (setup-time use, raises).
Eigen::MatrixXd matrix(nb::handle h, Eigen::Index rows, Eigen::Index cols, const char* name) {
  RowMatrixXd m(rows, cols);
  if (!fill(h, m.data(), rows, cols, Shape::kMatrix))
    throw nb::value_error((std::string(name) + ": expected shape (" + std::to_string(rows) + ", " +
                           std::to_string(cols) + ")").c_str());
  return m;
}

Eigen::VectorXd vector(nb::handle h, Eigen::Index n, const char* name) {
  Eigen::VectorXd v(n);
  if (!fill_vector(h, v))
    throw nb::value_error((std::string(name) + ": expected shape (" + std::to_string(n) + ",)").c_str());
  return v;
}

/// A scalar broadcast to n entries, or n entries.
Eigen::VectorXd per_joint(nb::handle h, Eigen::Index n, const char* name) {
  double s;
  if (nb::try_cast(h, s, true)) return Eigen::VectorXd::Constant(n, s);
  return vector(h, n, name);
}

void fill_dynamics(nb::handle d, mpic::TaskDynamics& dyn, int n, bool& ok) {
  auto get = [&](const char* key) -> nb::object {
    if (nb::isinstance<nb::dict>(d)) {
      nb::dict dd = nb::borrow<nb::dict>(d);
      return dd.contains(key) ? nb::object(dd[key]) : nb::none();
    }
    return nb::hasattr(d, key) ? nb::object(d.attr(key)) : nb::none();
  };
  RowMatrixXd M(n, n), J(6, n), R(3, 3);
  ok = fill(get("M"), M.data(), n, n, Shape::kMatrix) && fill(get("J"), J.data(), 6, n, Shape::kMatrix) &&
       fill(get("rotation"), R.data(), 3, 3, Shape::kMatrix) && fill_vector(get("nle"), dyn.nle) &&
       fill_vector(get("gravity"), dyn.gravity) && fill(get("Jdot_qdot"), dyn.Jdot_qdot.data(), 6, 1, Shape::kVector) &&
       fill(get("position"), dyn.position.data(), 3, 1, Shape::kVector);
  if (!ok) return;
  dyn.M = M;
  dyn.J = J;
  dyn.rotation = R;
  nb::object Minv = get("Minv");
  if (Minv.is_none()) {
    dyn.Minv = dyn.M.inverse();  // (allocates; the caller's Python loop does anyway)
  } else {
    RowMatrixXd Mi(n, n);
    ok = fill(Minv, Mi.data(), n, n, Shape::kMatrix);
    if (ok) dyn.Minv = Mi;
  }
}

}  // namespace

void bind_arm(nb::module_& mod) {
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

  // ------------------------------------------------------------------ ArmSettings (defaults live in C++)
  nb::class_<mpic::ArmSettings>(mod, "ArmSettings", "Settings of the arm controller (every default is C++'s).")
      .def(nb::init<>())
      .def_rw("dt", &mpic::ArmSettings::dt, "control period [s]")
      .def_prop_rw("pinv_damping", [](const mpic::ArmSettings& s) { return s.pinv.damping; },
                   [](mpic::ArmSettings& s, double v) { s.pinv.damping = v; }, "lambda_max of the damped J^+")
      .def_prop_rw("pinv_threshold", [](const mpic::ArmSettings& s) { return s.pinv.threshold; },
                   [](mpic::ArmSettings& s, double v) { s.pinv.threshold = v; },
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
      .def_prop_rw("collision_detection", [](const mpic::ArmSettings& s) { return s.detection.collision; },
                   [](mpic::ArmSettings& s, bool v) { s.detection.collision = v; }, "collision detection (CD3) on the observer's unexplained torque; needs observer_gain > 0")
      .def_prop_rw("collision_compliant", [](const mpic::ArmSettings& s) { return s.detection.collision_compliant; },
                   [](mpic::ArmSettings& s, bool v) { s.detection.collision_compliant = v; }, "reaction to a collision: False = stop (the braking path, default), True = compliant (zero stiffness, gravity held)")
      .def_prop_rw("collision_fraction", [](const mpic::ArmSettings& s) { return s.detection.collision_fraction; },
                   [](mpic::ArmSettings& s, double v) { s.detection.collision_fraction = v; }, "collision threshold per joint = collision_fraction x its torque limit, clamped to [collision_min, collision_max]")
      .def_prop_rw("collision_min", [](const mpic::ArmSettings& s) { return s.detection.collision_min; },
                   [](mpic::ArmSettings& s, double v) { s.detection.collision_min = v; }, "[N m] smallest collision threshold")
      .def_prop_rw("collision_max", [](const mpic::ArmSettings& s) { return s.detection.collision_max; },
                   [](mpic::ArmSettings& s, double v) { s.detection.collision_max = v; }, "[N m] largest collision threshold (and that of a joint without a torque limit)")
      .def_prop_rw("compliant_damping", [](const mpic::ArmSettings& s) { return s.detection.compliant_damping; },
                   [](mpic::ArmSettings& s, double v) { s.detection.compliant_damping = v; }, "[N m s/rad] joint damping of the compliant reaction")
      .def_prop_rw("mismatch_detection", [](const mpic::ArmSettings& s) { return s.detection.mismatch; },
                   [](mpic::ArmSettings& s, bool v) { s.detection.mismatch = v; }, "model-mismatch detection (CD4) on")
      .def_prop_rw("mismatch_stop", [](const mpic::ArmSettings& s) { return s.detection.mismatch_stop; },
                   [](mpic::ArmSettings& s, bool v) { s.detection.mismatch_stop = v; }, "reaction to a model mismatch: False = keep running and flag (default), True = stop")
      .def_prop_rw("mismatch_fraction", [](const mpic::ArmSettings& s) { return s.detection.mismatch_fraction; },
                   [](mpic::ArmSettings& s, double v) { s.detection.mismatch_fraction = v; }, "mismatch threshold per joint = mismatch_fraction x its torque limit, clamped to [mismatch_min, mismatch_max]")
      .def_prop_rw("mismatch_min", [](const mpic::ArmSettings& s) { return s.detection.mismatch_min; },
                   [](mpic::ArmSettings& s, double v) { s.detection.mismatch_min = v; }, "[N m]")
      .def_prop_rw("mismatch_max", [](const mpic::ArmSettings& s) { return s.detection.mismatch_max; },
                   [](mpic::ArmSettings& s, double v) { s.detection.mismatch_max = v; }, "[N m]")
      .def_prop_rw("mismatch_time", [](const mpic::ArmSettings& s) { return s.detection.mismatch_time; },
                   [](mpic::ArmSettings& s, double v) { s.detection.mismatch_time = v; }, "[s] how long the slow residual must stay above its threshold")
      .def_prop_rw("detection_baseline_time", [](const mpic::ArmSettings& s) { return s.detection.baseline_time; },
                   [](mpic::ArmSettings& s, double v) { s.detection.baseline_time = v; }, "[s] time constant of the slow part (baseline) of the residual")
      .def_prop_rw("detection_warmup_time", [](const mpic::ArmSettings& s) { return s.detection.warmup_time; },
                   [](mpic::ArmSettings& s, double v) { s.detection.warmup_time = v; }, "[s] after a (re)start of the observer: no detection")
      .def_prop_rw("joint_limits", [](const mpic::ArmSettings& s) { return s.joint_limits.enabled; },
                   [](mpic::ArmSettings& s, bool v) { s.joint_limits.enabled = v; },
                   "the joint-limit rows (JL1-JL3, docs/theory.md) on; False = the model's limits are ignored")
      .def_prop_rw("joint_position_margin", [](const mpic::ArmSettings& s) { return s.joint_limits.position_margin; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.position_margin = v; },
                   "[rad] the joint range is shrunk by this on each side")
      .def_prop_rw("joint_velocity_margin", [](const mpic::ArmSettings& s) { return s.joint_limits.velocity_margin; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.velocity_margin = v; },
                   "[-] fraction of the velocity limit kept in reserve")
      .def_prop_rw("joint_brake_acceleration",
                   [](const mpic::ArmSettings& s) { return s.joint_limits.brake_acceleration; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.brake_acceleration = v; },
                   "[rad/s^2] deceleration of the braking-distance bound")
      .def_prop_rw("joint_correction_acceleration",
                   [](const mpic::ArmSettings& s) { return s.joint_limits.correction_acceleration; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.correction_acceleration = v; },
                   "[rad/s^2] the most the rows ask of a joint above its bound")
      .def_prop_rw("joint_regularization", [](const mpic::ArmSettings& s) { return s.joint_limits.regularization; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.regularization = v; },
                   "rho of the filter QP (JL3)")
      .def_prop_rw("singular_value_threshold",
                   [](const mpic::ArmSettings& s) { return s.joint_limits.singular_value_threshold; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.singular_value_threshold = v; },
                   "[m] below this sigma_min of J: the singular zone (damped least squares, hidden motion damped); 0 = off")
      .def_prop_rw("singular_damping_time",
                   [](const mpic::ArmSettings& s) { return s.joint_limits.singular_damping_time; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.singular_damping_time = v; },
                   "[s] time constant of the damping of the joint motion in the singular zone")
      .def_prop_rw("singular_acceleration",
                   [](const mpic::ArmSettings& s) { return s.joint_limits.singular_acceleration; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.singular_acceleration = v; },
                   "[rad/s^2] A_s: |nu_i| <= A_s in the singular zone (its least squares' box); >= joint_correction_acceleration")
      .def_prop_rw("joint_limit_rows", [](const mpic::ArmSettings& s) { return s.joint_limits.qp_rows; },
                   [](mpic::ArmSettings& s, bool v) { s.joint_limits.qp_rows = v; },
                   "MPIC: the joint bounds also as rows of the QP's task velocity box (JR1-JR4, docs/theory.md)")
      .def_prop_rw("joint_limit_filter", [](const mpic::ArmSettings& s) { return s.joint_limits.filter; },
                   [](mpic::ArmSettings& s, bool v) { s.joint_limits.filter = v; },
                   "the joint-limit filter (JL3) applied; False = the rows and the singular zone only (tests)")
      .def_prop_rw("joint_row_damping", [](const mpic::ArmSettings& s) { return s.joint_limits.row_damping; },
                   [](mpic::ArmSettings& s, double v) { s.joint_limits.row_damping = v; },
                   "[m] lambda of the rows' damped pseudo-inverse")
      .def_rw("task_velocity_filter", &mpic::ArmSettings::task_velocity_filter,
              "IC: keep the task speed bound (ArmController.task_velocity_limits) as a safety filter (TV1-TV2)")
      .def_rw("task_correction_acceleration", &mpic::ArmSettings::task_correction_acceleration,
              "[m/s^2, rad/s^2] how hard an axis beyond its speed bound is slowed (TV1)")
      .def("validate", &mpic::ArmSettings::validate);

  // ------------------------------------------------------------------ ArmOutput
  nb::class_<mpic::ArmOutput>(mod, "ArmOutput", "Result of one ArmController step.")
      .def_ro("tau", &mpic::ArmOutput::tau, "joint torque command [N m]")
      .def_ro("nu", &mpic::ArmOutput::nu, "joint acceleration nu of eq. 2-4 [rad/s^2]")
      .def_ro("u", &mpic::ArmOutput::u, "task acceleration the impedance law asked for [m/s^2; rad/s^2]")
      .def_ro("u_applied", &mpic::ArmOutput::u_applied,
              "task acceleration applied, J nu + Jdot qdot: u unless the joint-limit rows changed nu")
      .def_ro("p", &mpic::ArmOutput::p, "task pose [m; rad]")
      .def_ro("v", &mpic::ArmOutput::v, "task velocity [m/s; rad/s]")
      .def_prop_ro("status", [](const mpic::ArmOutput& o) { return o.status; })
      .def_ro("flags", &mpic::ArmOutput::flags, "bitwise OR of mpic.ArmFlag values")
      .def_ro("mpic_flags", &mpic::ArmOutput::mpic_flags, "MpicOutput.flags of the MPIC update")
      .def_ro("iterations", &mpic::ArmOutput::iterations)
      .def_ro("slack", &mpic::ArmOutput::slack)
      .def_ro("solve_time", &mpic::ArmOutput::solve_time, "impedance law wall time [s]")
      .def_ro("step_time", &mpic::ArmOutput::step_time, "step wall time [s]")
      .def_ro("manipulability", &mpic::ArmOutput::manipulability)
      .def_ro("limit_joint", &mpic::ArmOutput::limit_joint, "first joint (0-based) its position bound held back, -1 none")
      .def_ro("min_singular_value", &mpic::ArmOutput::min_singular_value, "sigma_min of J (estimate) [m or rad]")
      .def_ro("tau_ext", &mpic::ArmOutput::tau_ext, "observer's external joint torque r (momentum observer) [N m]")
      .def_ro("tau_unexplained", &mpic::ArmOutput::tau_unexplained,
              "r + J^T f_ff: the external joint torque the measured wrench does not explain [N m]")
      .def("__repr__", [](const mpic::ArmOutput& o) {
        return std::string("<mpic.ArmOutput status=") + mpic::to_string(o.status) + " flags=" +
               std::to_string(o.flags) + ">";
      });

  // ------------------------------------------------------------------ ArmController
  nb::class_<PyArmController>(mod, "ArmController",
                              "One control tick from joint measurements to joint torques (eqs. 1-4, IC or MPIC).")
      .def(
          "__init__",
          [](PyArmController* self, const mpic::ArmModel& arm, const mpic::Impedance& imp, double dt,
             nb::object controller, nb::object settings, nb::kwargs kw) {
            mpic::ArmSettings s;
            if (!settings.is_none()) {
              if (!nb::try_cast(settings, s, false))
                throw nb::value_error("settings: expected a mpic.ArmSettings");
            }
            s.dt = dt;
            nb::object so = nb::cast(s);
            for (auto [k, v] : kw) {
              const std::string key = nb::cast<std::string>(k);
              if (key == "dt" || !nb::hasattr(so, key.c_str()) || key.rfind("__", 0) == 0 || key == "validate")
                throw nb::value_error(("ArmController: unknown setting '" + key + "' (see mpic.ArmSettings)").c_str());
              try {
                nb::setattr(so, key.c_str(), v);
              } catch (nb::python_error&) {
                nb::object cur = so.attr(key.c_str());
                throw nb::value_error((key + ": expected a " +
                                       nb::cast<std::string>(cur.type().attr("__name__")) + ", got " +
                                       nb::cast<std::string>(nb::repr(v)))
                                          .c_str());
              }
            }
            s = nb::cast<mpic::ArmSettings>(so);
            mpic::MPIC* m = nullptr;
            if (!controller.is_none()) {
              PyMPIC* pm = nullptr;
              if (!nb::try_cast(controller, pm, false) || pm == nullptr)
                throw nb::value_error("controller: expected None (IC) or a mpic.MPIC");
              m = &pm->ctrl;
            }
            new (self) PyArmController(arm, imp, s, controller, m);
          },
          "arm"_a, "impedance"_a, "dt"_a = 0.002, "controller"_a.none() = nb::none(), "settings"_a.none() = nb::none(),
          "kwargs"_a,
          "arm: mpic.ArmModel; impedance: mpic.Impedance (6-D); dt [s]; controller: None = IC (eq. 6) or a "
          "mpic.MPIC with the same impedance and dt; settings: mpic.ArmSettings; keywords set its fields "
          "(e.g. compensate_damping=True).")
      .def_prop_ro("dof", [](const PyArmController& c) { return c.ctrl.dof(); })
      .def_prop_ro("horizon", [](const PyArmController& c) { return c.ctrl.horizon(); })
      .def_prop_ro("is_mpic", [](const PyArmController& c) { return c.ctrl.is_mpic(); })
      .def_prop_ro("impedance", [](const PyArmController& c) { return c.ctrl.impedance(); },
                   "the impedance in use (a copy; the MPIC's when there is one)")
      .def_prop_ro("controller", [](const PyArmController& c) { return c.mpic_obj; })
      .def_prop_ro("settings", [](const PyArmController& c) { return c.ctrl.settings(); })
      .def_prop_ro("torque_limits", [](const PyArmController& c) { return c.ctrl.torque_limits(); })
      .def_prop_rw(
          "task_origin", [](const PyArmController& c) { return Eigen::Vector3d(c.ctrl.task_origin()); },
          [](PyArmController& c, nb::handle v) { c.ctrl.set_task_origin(vector(v, 3, "task_origin")); },
          "world position of the task-frame origin [m]")
      .def_prop_rw(
          "R_ref", [](const PyArmController& c) { return Eigen::Matrix3d(c.ctrl.R_ref()); },
          [](PyArmController& c, nb::handle v) { c.ctrl.set_R_ref(matrix(v, 3, 3, "R_ref")); },
          "reference orientation (p[3:] = log3(R R_ref^T))")
      .def_prop_rw(
          "posture",
          [](const PyArmController& c) {
            return nb::make_tuple(c.ctrl.posture_q(), c.ctrl.posture_stiffness(), c.ctrl.posture_damping());
          },
          [](PyArmController& c, nb::handle t) {
            nb::sequence seq;
            if (!nb::try_cast(t, seq) || nb::len(t) != 3)
              throw nb::value_error("posture: expected (q0 or None, stiffness, damping)");
            nb::object q0 = t[0];
            const int n = c.ctrl.dof();
            c.ctrl.set_posture(q0.is_none() ? Eigen::VectorXd() : vector(q0, n, "posture q0"),
                               per_joint(t[1], n, "posture stiffness"), per_joint(t[2], n, "posture damping"));
          },
          "(q0 [rad], stiffness [N m/rad], damping [N m s/rad]) of the nullspace posture; q0 None = first q")
      .def(
          "step",
          [](PyArmController& c, nb::handle t, nb::handle q, nb::handle dq, nb::handle wrench, nb::handle p_ref,
             nb::handle v_ref, nb::handle a_ref, nb::handle wrench_ff, nb::handle brake, nb::handle tau_last,
             nb::handle dynamics, nb::handle u) {
            mpic::ArmInput& in = c.in;
            double tt = std::numeric_limits<double>::quiet_NaN();
            bool ok = t.is_none() || nb::try_cast(t, tt, true);
            in.t = tt;
            bool brake_flag = false;
            ok = (brake.is_none() || nb::try_cast(brake, brake_flag, true)) && ok;
            ok = ok && fill_vector(q, in.q) && fill_vector(dq, in.dq) && fill_vector(wrench, in.wrench) &&
                      fill_rows(p_ref, in.p_ref) && fill_rows(v_ref, in.v_ref) && fill_rows(a_ref, in.a_ref);
            in.use_wrench_ff = !wrench_ff.is_none();
            if (in.use_wrench_ff) ok = ok && fill_vector(wrench_ff, in.wrench_ff);
            in.use_tau_last = !tau_last.is_none();
            if (in.use_tau_last) ok = ok && fill_vector(tau_last, in.tau_last);
            in.use_dynamics = !dynamics.is_none();
            if (in.use_dynamics && ok) {
              try {
                fill_dynamics(dynamics, in.dynamics, c.ctrl.dof(), ok);
              } catch (nb::python_error&) {
                ok = false;
              }
            }
            in.use_u_command = !u.is_none();
            if (in.use_u_command) ok = ok && fill(u, in.u_command.data(), 6, 1, Shape::kVector);
            in.brake = brake_flag;
            in.malformed = !ok;
            c.ctrl.step(in, c.out);
            return c.out;  // a copy
          },
          "t"_a.none(), "q"_a.none(), "dq"_a.none(), "wrench"_a.none(), "p_ref"_a.none(), "v_ref"_a.none(),
          "a_ref"_a.none(), "wrench_ff"_a.none() = nb::none(), "brake"_a.none() = false, "tau_last"_a.none() = nb::none(), "dynamics"_a.none() = nb::none(),
          "u"_a.none() = nb::none(),
          "One control tick; never raises. t [s] (NaN = unchecked); q, dq (n,); wrench (6,) f_ext, the wrench the "
          "ee exerts on the environment (world axes, about the ee point); p_ref, v_ref, a_ref (H, 6) or (6,); "
          "wrench_ff (6,) for J^T f in eq. 1 (default: wrench); brake: request the braking command; tau_last (n,): "
          "the robot's last command for the low-pass / rate limit; dynamics: dict with M, nle, gravity, J, "
          "Jdot_qdot, position, rotation (, Minv) instead of the model's; u (6,): a task acceleration from the caller's "
          "own impedance law instead of IC / MPIC.")
      .def(
          "set_ft_sensor",
          [](PyArmController& c, const std::string& frame, double tool_mass, nb::handle com) {
            c.ctrl.set_ft_sensor(frame, tool_mass, vector(com, 3, "tool_com_in_sensor"));
          },
          "frame"_a, "tool_mass"_a, "tool_com_in_sensor"_a,
          "The F/T sensor frame (rigid on the ee joint) and the tool it carries: mass [kg], centre of mass in "
          "the sensor frame [m].")
      .def(
          "sensor_wrench",
          [](PyArmController& c, nb::handle q, nb::handle w) {
            mpic::Vector6d ws, f, ff;
            if (!fill_vector(q, c.qbuf) || !fill(w, ws.data(), 6, 1, Shape::kVector))
              throw nb::value_error("sensor_wrench: q must have shape (n,) and w_s shape (6,)");
            if (!c.ctrl.sensor_wrench(c.qbuf, ws, f, ff))
              throw nb::value_error("sensor_wrench: needs set_ft_sensor() and finite q");
            return nb::make_tuple(Eigen::VectorXd(f), Eigen::VectorXd(ff));
          },
          "q"_a, "w_s"_a,
          "(f_ext, f_ff): a wrench as the F/T sensor reports it (robot on tool, sensor frame, about its origin) "
          "at joint angles q, at the ee point in world axes: f_ff the same wrench, f_ext with the tool's weight "
          "added (the paper's f_ext).")
      .def(
          "task_state",
          [](PyArmController& c, nb::handle q, nb::handle dq) {
            const int n = c.ctrl.dof();
            Eigen::VectorXd qq = vector(q, n, "q"), dd = vector(dq, n, "dq");
            mpic::Vector6d p, v;
            if (!c.ctrl.task_state(qq, dd, p, v))
              throw nb::value_error("task_state: q, dq must be finite (and the model must have kinematics)");
            return nb::make_tuple(Eigen::VectorXd(p), Eigen::VectorXd(v));
          },
          "q"_a, "dq"_a, "(p, v): the task state at (q, dq) [m; rad], [m/s; rad/s].")
      .def("last_dynamics",
           [](const PyArmController& c) {
             const mpic::TaskDynamics& d = c.ctrl.dynamics();
             nb::dict r;
             r["M"] = Eigen::MatrixXd(d.M);
             r["Minv"] = Eigen::MatrixXd(d.Minv);
             r["nle"] = Eigen::VectorXd(d.nle);
             r["gravity"] = Eigen::VectorXd(d.gravity);
             r["J"] = Eigen::MatrixXd(d.J);
             r["Jdot_qdot"] = Eigen::VectorXd(d.Jdot_qdot);
             r["position"] = Eigen::VectorXd(d.position);
             r["rotation"] = Eigen::MatrixXd(d.rotation);
             return r;
           },
           "The dynamics terms of the last step or task_state (copies): M, Minv, nle, gravity, J, Jdot_qdot, "
           "position, rotation.")
      .def("reset", [](PyArmController& c) { c.ctrl.reset(); }, "Forgets time, filters, brake state, warm start.")
      .def("set_impedance",
           [](PyArmController& c, nb::handle imp, nb::handle damping, nb::handle stiffness) {
             c.ctrl.set_impedance(impedance_arg(imp, damping, stiffness));
           },
           "impedance"_a, "damping"_a.none() = nb::none(), "stiffness"_a.none() = nb::none(),
           "Online 6-D impedance (IC or the MPIC's, in place): the next step() uses it.")
      .def("events",
           [](const PyArmController& c) {
             const mpic::ArmEvents& e = c.ctrl.events();
             nb::dict d;
             d["joint_limit_t"] = e.joint_limit_t;
             d["joint_limit_joint"] = e.joint_limit_joint;
             d["joint_limit_steps"] = e.joint_limit_steps;
             d["joint_velocity_t"] = e.joint_velocity_t;
             d["joint_velocity_joint"] = e.joint_velocity_joint;
             d["joint_velocity_steps"] = e.joint_velocity_steps;
             d["singular_t"] = e.singular_t;
             d["singular_steps"] = e.singular_steps;
             d["task_velocity_t"] = e.task_velocity_t;
             d["task_velocity_steps"] = e.task_velocity_steps;
             d["collision_t"] = e.collision_t;
             d["collision_joint"] = e.collision_joint;
             d["collision_torque"] = e.collision_torque;
             d["collision_threshold"] = e.collision_threshold;
             d["collision_reaction"] = c.ctrl.settings().detection.collision_compliant ? "compliant" : "stop";
             d["mismatch_t"] = e.mismatch_t;
             d["mismatch_joint"] = e.mismatch_joint;
             d["mismatch_torque"] = e.mismatch_torque;
             d["mismatch_threshold"] = e.mismatch_threshold;
             d["mismatch_steps"] = e.mismatch_steps;
             d["mismatch_reaction"] = c.ctrl.settings().detection.mismatch_stop ? "stop" : "flag";
             return d;
           },
           "What held the arm back since construction or reset(): first time [s] (NaN = never), joint (0-based), "
           "number of steps, for the joint-limit, joint-velocity-limit and singular-pose flags.")
      .def_prop_rw(
          "task_velocity_limits",
          [](const PyArmController& c) {
            const mpic::TaskVelocityFilter& f = c.ctrl.task_velocity_filter();
            return nb::make_tuple(mpic::Vector6d(f.v_min()), mpic::Vector6d(f.v_max()));
          },
          [](PyArmController& c, nb::handle t) {
            if (!nb::isinstance<nb::sequence>(t) || nb::len(t) != 2)
              throw nb::value_error("task_velocity_limits: expected (velocity_min, velocity_max), 6 values each");
            c.ctrl.set_task_velocity_limits(vector(t[0], 6, "task_velocity_limits[0] (velocity_min)"),
                                            vector(t[1], 6, "task_velocity_limits[1] (velocity_max)"));
          },
          "(velocity_min, velocity_max) [m/s; rad/s] per task axis of the IC's task speed filter "
          "(task_velocity_filter), +-inf = none")
      .def_prop_ro("task_velocity_filter_active",
                   [](const PyArmController& c) { return c.ctrl.task_velocity_filter_active(); })
      .def_prop_ro("detection_thresholds",
                   [](const PyArmController& c) {
                     const mpic::ResidualMonitor& m = c.ctrl.residual_monitor();
                     nb::dict d;
                     d["collision"] = Eigen::VectorXd(m.collision_thresholds());
                     d["mismatch"] = Eigen::VectorXd(m.mismatch_thresholds());
                     d["baseline"] = Eigen::VectorXd(m.baseline());
                     return d;
                   },
                   "The detection's per-joint thresholds [N m] (collision tau_c, mismatch tau_m) and the residual's "
                   "slow part b (empty when the observer or the detection is off).")
      .def_prop_ro("joint_limit_rows_active", [](const PyArmController& c) { return c.ctrl.joint_limit_rows_active(); },
                   "MPIC: the joint-limit rows (JR1-JR4) are in use (joint_limit_rows on, a finite velocity bound)")
      .def_prop_ro("joint_limit_rows",
                   [](const PyArmController& c) {
                     nb::dict d;
                     d["velocity_min"] = Eigen::VectorXd(c.ctrl.joint_limit_rows_min());
                     d["velocity_max"] = Eigen::VectorXd(c.ctrl.joint_limit_rows_max());
                     d["pinv"] = Eigen::MatrixXd(c.ctrl.joint_limit_rows_pinv());
                     return d;
                   },
                   "The rows of the last step (copies): the task velocity box given to the QP (JR3) and the "
                   "damped J+ (JR1), n x 6.")
      .def_prop_ro("joint_limit_bounds",
                   [](const PyArmController& c) {
                     const mpic::JointLimitFilter& f = c.ctrl.joint_limit_filter();
                     nb::dict d;
                     d["lower"] = f.lower();
                     d["upper"] = f.upper();
                     d["velocity"] = f.velocity();
                     d["v_min"] = f.v_min();
                     d["v_max"] = f.v_max();
                     d["nu_min"] = f.nu_min();
                     d["nu_max"] = f.nu_max();
                     return d;
                   },
                   "The joint-limit rows of the last step (copies): range with the margin, velocity limit with the "
                   "margin, the bounds v_min/v_max on the next velocity (JL1) and nu_min/nu_max on nu (JL2).")
      .def("status_counts", [](const PyArmController& c) {
        nb::dict d;
        const auto& n = c.ctrl.status_counts();
        for (int i = 0; i < mpic::kStatusCount; ++i) d[mpic::to_string(static_cast<mpic::Status>(i))] = n[i];
        return d;
      });
}

}  // namespace mpic_py
