// The pieces of the arm binding (mpic._core.ArmModel, ArmSettings, ArmOutput, ArmController):
// the array conversions they share and the function that binds each class. Private to bindings/.
#pragma once

#include <mpic/arm_controller.hpp>

#include <cstddef>

#include "common.hpp"

namespace mpic_py {

enum class Shape { kVector, kMatrix, kRows };

/// Copies a float64 array into dst (row-major rows x cols) without raising; false when h is not
/// such an array. kVector: 1-D of length rows; kMatrix: (rows, cols); kRows: (rows, cols) or (cols,)
/// broadcast to every row. Fast path: a C-contiguous float64 ndarray.
bool fill(nb::handle h, double* dst, std::size_t rows, std::size_t cols, Shape shape);
bool fill_vector(nb::handle h, Eigen::VectorXd& v);
bool fill_rows(nb::handle h, RowMatrixXd& m);
/// A column-major Eigen matrix from a (rows, cols) array (setup-time use, raises ValueError naming `name`).
Eigen::MatrixXd matrix(nb::handle h, Eigen::Index rows, Eigen::Index cols, const char* name);
Eigen::VectorXd vector(nb::handle h, Eigen::Index n, const char* name);
/// A scalar broadcast to n entries, or n entries.
Eigen::VectorXd per_joint(nb::handle h, Eigen::Index n, const char* name);
/// TaskDynamics from a dict or an object with M, nle, gravity, J, Jdot_qdot, position, rotation
/// (, Minv); ok = false when one is missing or has the wrong shape.
void fill_dynamics(nb::handle d, mpic::TaskDynamics& dyn, int n, bool& ok);

void bind_arm_model(nb::module_& mod);     // ArmFlag, ArmModel (bindings/arm_model.cpp)
void bind_arm_settings(nb::module_& mod);  // ArmSettings (bindings/arm_settings.cpp)
void bind_arm_output(nb::module_& mod);    // ArmOutput (bindings/arm_output.cpp)

}  // namespace mpic_py
