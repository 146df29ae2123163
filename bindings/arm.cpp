// Python binding of the arm controller (mpic::ArmController; the model, settings and result are in
// arm_model.cpp, arm_settings.cpp and arm_output.cpp). Names mirror C++.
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
#include "arm_parts.hpp"
#include "py_arm.hpp"

namespace mpic_py {

void bind_arm(nb::module_& mod) {
  bind_arm_model(mod);
  bind_arm_settings(mod);
  bind_arm_output(mod);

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
