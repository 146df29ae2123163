// The arm binding's array conversions (arm_parts.hpp): the step path's copies never raise,
// the setup path's raise a ValueError naming the parameter.
#include "arm_parts.hpp"

#include <string>

namespace mpic_py {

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

}  // namespace mpic_py
