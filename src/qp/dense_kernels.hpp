// Internal dense kernels that allocate nothing whatever the size (online rebuilds of the
// impedance-dependent terms: CondensedProblem::set_impedance, DualActiveSetSolver::update_hessian).
#pragma once

#include <Eigen/Dense>
#include <cmath>

namespace mpic::detail {

/// In-place Cholesky A = Uᵀ U of an SPD matrix, U upper triangular: the upper triangle of U is
/// written, its strict lower triangle is left as it is. Column dot products over contiguous
/// memory. Returns false if A is not (numerically) positive definite.
inline bool cholesky_upper(Eigen::MatrixXd& U, const Eigen::MatrixXd& A) noexcept {
  const Eigen::Index n = A.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    const double d = A(j, j) - U.col(j).head(j).squaredNorm();
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double ujj = std::sqrt(d);
    U(j, j) = ujj;
    for (Eigen::Index i = j + 1; i < n; ++i) U(j, i) = (A(j, i) - U.col(j).head(j).dot(U.col(i).head(j))) / ujj;
  }
  return true;
}

/// Solves Uᵀ U x = b in place (x holds b on entry) with the factor of cholesky_upper: the
/// forward solve down the contiguous columns of U, then the back substitution.
inline void cholesky_solve_upper(const Eigen::MatrixXd& U, Eigen::Ref<Eigen::VectorXd> x) noexcept {
  const Eigen::Index n = x.size();
  for (Eigen::Index i = 0; i < n; ++i) x[i] = (x[i] - U.col(i).head(i).dot(x.head(i))) / U(i, i);  // Uᵀ y = b
  for (Eigen::Index i = n - 1; i >= 0; --i) {  // U x = y
    double s = x[i];
    for (Eigen::Index k = i + 1; k < n; ++k) s -= U(i, k) * x[k];
    x[i] = s / U(i, i);
  }
}

}  // namespace mpic::detail
