// Shared helpers of the binding translation units (array conversion, the Python-side MPIC).
#pragma once

#include <nanobind/nanobind.h>
#include <optional>
#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>

#include <mpic/mpic.hpp>
#include <mpic/control/energy_tank.hpp>

#include <cstring>
#include <string>

namespace mpic_py {

namespace nb = nanobind;
using namespace nb::literals;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using mpic::RowMatrixXd;


using Arr = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

/// Any array-like (ndarray, list, tuple, scalar) as a C-contiguous float64 array.
inline Arr as_array(nb::handle h, nb::object& keep, const char* name) {
  Arr a;
  if (nb::try_cast(h, a, true)) return a;
  nb::module_ np = nb::module_::import_("numpy");
  try {
    keep = np.attr("ascontiguousarray")(h, "dtype"_a = "float64");
  } catch (nb::python_error&) {
    throw nb::value_error((std::string(name) + ": must be a numeric array").c_str());
  }
  return nb::cast<Arr>(keep);
}

inline MatrixXd as_matrix_or_diag(nb::handle h, const char* name) {
  nb::object keep;
  Arr a = as_array(h, keep, name);
  if (a.ndim() == 1) {
    VectorXd v(a.shape(0));
    std::memcpy(v.data(), a.data(), sizeof(double) * v.size());
    for (Eigen::Index i = 0; i < v.size(); ++i)
      if (!(v[i] > 0.0) || !std::isfinite(v[i]))
        throw nb::value_error((std::string(name) + "[" + std::to_string(i) +
                               "]: must be finite and > 0 (positive definite), got " + std::to_string(v[i]))
                                  .c_str());
    return MatrixXd(v.asDiagonal());
  }
  if (a.ndim() == 2) {
    MatrixXd M(a.shape(0), a.shape(1));
    for (size_t i = 0; i < a.shape(0); ++i)
      for (size_t j = 0; j < a.shape(1); ++j) M(i, j) = a.data()[i * a.shape(1) + j];
    return M;
  }
  throw nb::value_error((std::string(name) + ": must be a length-m vector or an m x m matrix, got ndim=" +
                         std::to_string(a.ndim())).c_str());
}

inline void copy_vector(nb::handle h, VectorXd& dst, const char* name) {
  nb::object keep;
  Arr a = as_array(h, keep, name);
  if (a.ndim() != 1 || static_cast<Eigen::Index>(a.shape(0)) != dst.size())
    throw nb::value_error((std::string(name) + ": expected shape (" + std::to_string(dst.size()) + ",)").c_str());
  std::memcpy(dst.data(), a.data(), sizeof(double) * dst.size());
}

/// (cols,) broadcast to every row, or (rows, cols).
inline void copy_rows(nb::handle h, RowMatrixXd& dst, const char* name) {
  nb::object keep;
  Arr a = as_array(h, keep, name);
  const size_t rows = dst.rows(), cols = dst.cols();
  if (a.ndim() == 1 && a.shape(0) == cols) {
    for (size_t k = 0; k < rows; ++k) std::memcpy(dst.row(k).data(), a.data(), sizeof(double) * cols);
  } else if (a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols) {
    std::memcpy(dst.data(), a.data(), sizeof(double) * rows * cols);
  } else {
    throw nb::value_error((std::string(name) + ": expected shape (" + std::to_string(cols) + ",) or (" +
                           std::to_string(rows) + ", " + std::to_string(cols) + ")").c_str());
  }
}

/// The inputs of one problem (x0, u_prev, x_ref, u_ref), checked and sized for p.
struct ProblemInputs {
  VectorXd x0, u_prev;
  RowMatrixXd x_ref, u_ref;
  ProblemInputs(const mpic::CondensedProblem& p, nb::handle x0_, nb::handle u_prev_, nb::handle x_ref_,
                nb::handle u_ref_)
      : x0(3 * p.m()), u_prev(p.m()), x_ref(p.horizon(), 3 * p.m()), u_ref(p.horizon(), p.m()) {
    copy_vector(x0_, x0, "x0");
    copy_vector(u_prev_, u_prev, "u_prev");
    copy_rows(x_ref_, x_ref, "x_ref");
    copy_rows(u_ref_, u_ref, "u_ref");
  }
};


/// An impedance from set_impedance(imp) or set_impedance(mass, damping, stiffness) (vectors =
/// diagonal); ValueError naming the parameter when it is not SPD or not finite.
inline mpic::Impedance impedance_arg(nb::handle imp, nb::handle damping, nb::handle stiffness) {
  mpic::Impedance* p = nullptr;
  if (damping.is_none() && stiffness.is_none()) {
    if (!nb::try_cast(imp, p, false) || p == nullptr)
      throw nb::value_error("impedance: expected a mpic.Impedance, or mass, damping and stiffness");
    return *p;
  }
  if (damping.is_none() || stiffness.is_none())
    throw nb::value_error("impedance: give a mpic.Impedance, or all of mass, damping and stiffness");
  return mpic::Impedance(as_matrix_or_diag(imp, "mass"), as_matrix_or_diag(damping, "damping"),
                         as_matrix_or_diag(stiffness, "stiffness"));
}

/// Python-side energy tank: the C++ tank once its dimension is known (at `initial`, or at the
/// first step). The parameters are validated at once, by a probe tank.
struct PyEnergyTank {
  double energy, energy_min, energy_max;
  std::optional<mpic::EnergyTank> tank;
  PyEnergyTank(double e, double lo, double hi) : energy(e), energy_min(lo), energy_max(hi) {
    Eigen::VectorXd one = Eigen::VectorXd::Ones(1);
    mpic::EnergyTank probe(e, lo, hi, mpic::Impedance::diagonal(one, one, one));  // throws ValueError
  }
  void start(const mpic::Impedance& initial) { tank.emplace(energy, energy_min, energy_max, initial); }
};

/// Python-side MPIC: owns the controller and its preallocated input/output.
struct PyMPIC {
  mpic::MPIC ctrl;
  mpic::MpicInput in;
  mpic::MpicOutput out;
  PyMPIC(const mpic::Impedance& imp, const mpic::Limits& lim, const mpic::MpicSettings& s)
      : ctrl(imp, lim, s), in(ctrl.make_input()), out(ctrl.make_output()) {}
};

/// The arm controller (bindings/arm.cpp).
void bind_arm(nb::module_& mod);
void bind_sim(nb::module_& mod);
void bind_fri(nb::module_& mod);
/// The energy tank (bindings/energy_tank.cpp) and the condensed problem (bindings/problem.cpp).
void bind_energy_tank(nb::module_& mod);
void bind_problem(nb::module_& mod);

}  // namespace mpic_py
