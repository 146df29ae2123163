// Python binding of one arm controller step's result (mpic.ArmOutput).
#include <nanobind/stl/string.h>

#include "arm_parts.hpp"

namespace mpic_py {

void bind_arm_output(nb::module_& mod) {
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
}

}  // namespace mpic_py
