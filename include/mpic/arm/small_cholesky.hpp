// mpic arm controller: Cholesky factorizations of small symmetric positive definite matrices
// for the per-tick work of the joint-limit rows (JR1), the singular-value estimate and the
// filter (JL3).
//
// A = L Lᵀ with L lower triangular, by the column-wise (Cholesky–Banachiewicz) recurrence
//
//   L_jj = √(A_jj − Σ_{k<j} L_jk²),   L_ij = (A_ij − Σ_{k<j} L_ik L_jk) / L_jj   (i > j),
//
// then A x = b by forward (L y = b) and back (Lᵀ x = y) substitution. The same arithmetic as
// Eigen::LLT, in plain loops: for the 6 × 6 matrices of the task (compile-time size, unrolled
// by the compiler) and the n × n ones of the joints (storage sized at setup), a
// fraction of Eigen's generic (blocked, expression-template) code path at these sizes. The
// results agree with Eigen::LLT to rounding (tests/cpp/test_arm.cpp, SmallCholesky*).
// No allocation, never throws; factor() returns false when a pivot is not > 0 or not finite.
#pragma once

#include <Eigen/Dense>

#include <cmath>

namespace mpic::detail {

/// b ← (L Lᵀ)⁻¹ b for an N × N lower-triangular L read through L(i, j), i ≥ j (e.g. the
/// matrixLLT() of an Eigen::LLT<…, Lower>).
template <int N, class Mat>
void cholesky_solve_in_place(const Mat& L, double* b) noexcept {
  for (int i = 0; i < N; ++i) {  // L y = b
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= L(i, k) * b[k];
    b[i] = s / L(i, i);
  }
  for (int i = N - 1; i >= 0; --i) {  // Lᵀ x = y
    double s = b[i];
    for (int k = i + 1; k < N; ++k) s -= L(k, i) * b[k];
    b[i] = s / L(i, i);
  }
}

/// A = L Lᵀ for an SPD N × N matrix (N fixed), only A's lower triangle read.
template <int N>
struct FixedCholesky {
  double L[N][N] = {};  // lower triangle used

  template <class Mat>
  bool factor(const Mat& A) noexcept {
    for (int j = 0; j < N; ++j) {
      double d = A(j, j);
      for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k];
      if (!(d > 0.0) || !std::isfinite(d)) return false;
      const double ljj = std::sqrt(d);
      L[j][j] = ljj;
      const double inv = 1.0 / ljj;
      for (int i = j + 1; i < N; ++i) {
        double s = A(i, j);
        for (int k = 0; k < j; ++k) s -= L[i][k] * L[j][k];
        L[i][j] = s * inv;
      }
    }
    return true;
  }
  /// b ← A⁻¹ b (b: N entries, contiguous)
  void solve_in_place(double* b) const noexcept {
    cholesky_solve_in_place<N>([this](int i, int k) { return L[i][k]; }, b);
  }
  void solve_in_place(Eigen::Matrix<double, N, 1>& b) const noexcept { solve_in_place(b.data()); }
};

/// The same for an m × m matrix, m ≤ the size given to resize() (the joint space; the storage
/// is sized at setup). A is read through A(i, j), i ≥ j, so a gathered sub-matrix needs no copy.
struct JointCholesky {
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> L;
  int n = 0;

  void resize(int max_size) { L.setZero(max_size, max_size); }  ///< setup (allocates)

  template <class Mat>
  bool factor(const Mat& A, int size) noexcept {
    if (size < 0 || size > L.rows()) return false;
    n = size;
    for (int j = 0; j < n; ++j) {
      const double* Lj = &L(j, 0);
      double d = A(j, j);
      for (int k = 0; k < j; ++k) d -= Lj[k] * Lj[k];
      if (!(d > 0.0) || !std::isfinite(d)) return false;
      const double ljj = std::sqrt(d);
      L(j, j) = ljj;
      const double inv = 1.0 / ljj;
      for (int i = j + 1; i < n; ++i) {
        const double* Li = &L(i, 0);
        double s = A(i, j);
        for (int k = 0; k < j; ++k) s -= Li[k] * Lj[k];
        L(i, j) = s * inv;
      }
    }
    return true;
  }
  /// b ← A⁻¹ b (b: n entries, contiguous)
  void solve_in_place(double* b) const noexcept {
    for (int i = 0; i < n; ++i) {
      const double* Li = &L(i, 0);
      double s = b[i];
      for (int k = 0; k < i; ++k) s -= Li[k] * b[k];
      b[i] = s / Li[i];
    }
    for (int i = n - 1; i >= 0; --i) {
      double s = b[i];
      for (int k = i + 1; k < n; ++k) s -= L(k, i) * b[k];
      b[i] = s / L(i, i);
    }
  }
};

}  // namespace mpic::detail
