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

}  // namespace mpic::detail
