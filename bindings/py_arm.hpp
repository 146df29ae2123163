// The Python-side arm controller (shared by the arm and simulation bindings).
#pragma once

#include <mpic/arm/arm_controller.hpp>

#include "common.hpp"

namespace mpic_py {

/// Python-side arm controller: the controller, its preallocated input/output, and the Python
/// MPIC it uses (kept alive).
struct PyArmController {
  nb::object mpic_obj;  // keeps the MPIC alive
  mpic::ArmController ctrl;
  mpic::ArmInput in;
  mpic::ArmOutput out;
  Eigen::VectorXd qbuf;  // sensor_wrench's joint angles
  PyArmController(const mpic::ArmModel& arm, const mpic::Impedance& imp, const mpic::ArmSettings& s, nb::object mp,
                  mpic::MPIC* m)
      : mpic_obj(std::move(mp)), ctrl(arm, imp, s, m), in(ctrl.make_input()), out(ctrl.make_output()),
        qbuf(Eigen::VectorXd::Zero(arm.dof())) {}
};

}  // namespace mpic_py
