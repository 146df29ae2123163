// mpic arm controller: Cholesky factorizations of small symmetric positive definite matrices
// for the per-tick work of the joint-limit rows (JR1), the singular-value estimate and the
// filter (JL3).
//
// A = L Lᵀ with L lower triangular, by the column-wise (Cholesky–Banachiewicz) recurrence
//
//   L_jj = √(A_jj − Σ_{k<j} L_jk²),   L_ij = (A_ij − Σ_{k<j} L_ik L_jk) / L_jj   (i > j),
//
// then A x = b by forward (L y = b) and back (Lᵀ x = y) substitution, multiplying by the
// reciprocals of the diagonal. The arithmetic of Eigen::LLT, in plain loops: for the 6 × 6 matrices of the task (compile-time size, unrolled
// by the compiler) and the n × n ones of the joints (storage sized at setup), a
// fraction of Eigen's generic (blocked, expression-template) code path at these sizes. The
// results agree with Eigen::LLT to rounding (tests/cpp/test_arm.cpp, SmallCholesky*).
// No allocation, never throws; factor() returns false when a pivot is not > 0 or not finite.
#pragma once

#include <Eigen/Dense>

#include <cmath>

namespace mpic::detail {

/// b ← (L Lᵀ)⁻¹ b for an N × N lower-triangular L read through L(i, j), i ≥ j (e.g. the
/// matrixLLT() of an Eigen::LLT<…, Lower>); the reciprocals of its diagonal first, so that
/// the two (serial) substitutions multiply.
template <int N, class Mat>
inline void cholesky_solve_in_place(const Mat& L, double* b) noexcept {
  double inv[N];
  for (int i = 0; i < N; ++i) inv[i] = 1.0 / L(i, i);
  for (int i = 0; i < N; ++i) {  // L y = b
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= L(i, k) * b[k];
    b[i] = s * inv[i];
  }
  for (int i = N - 1; i >= 0; --i) {  // Lᵀ x = y
    double s = b[i];
    for (int k = i + 1; k < N; ++k) s -= L(k, i) * b[k];
    b[i] = s * inv[i];
  }
}

/// A = L Lᵀ for an SPD N × N matrix (N fixed), only A's lower triangle read.
template <int N>
struct FixedCholesky {
  Eigen::Matrix<double, N, N> L = Eigen::Matrix<double, N, N>::Zero();  // lower triangle used
  double inv[N] = {};                                                  // 1 / L_jj

  template <class Mat>
  bool factor(const Mat& A) noexcept {
    for (int j = 0; j < N; ++j) {
      double d = A(j, j);
      for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
      if (!(d > 0.0) || !std::isfinite(d)) return false;
      const double ljj = std::sqrt(d);
      L(j, j) = ljj;
      inv[j] = 1.0 / ljj;
      for (int i = j + 1; i < N; ++i) {
        double s = A(i, j);
        for (int k = 0; k < j; ++k) s -= L(i, k) * L(j, k);
        L(i, j) = s * inv[j];
      }
    }
    return true;
  }
  /// b ← A⁻¹ b (b: N entries, contiguous)
  void solve_in_place(double* b) const noexcept {
    for (int i = 0; i < N; ++i) {
      double s = b[i];
      for (int k = 0; k < i; ++k) s -= L(i, k) * b[k];
      b[i] = s * inv[i];
    }
    for (int i = N - 1; i >= 0; --i) {
      double s = b[i];
      for (int k = i + 1; k < N; ++k) s -= L(k, i) * b[k];
      b[i] = s * inv[i];
    }
  }
  void solve_in_place(Eigen::Matrix<double, N, 1>& b) const noexcept { solve_in_place(b.data()); }
  /// P ← P A⁻¹ for a column-major P with N columns (e.g. Jᵀ → Jᵀ A⁻¹): A⁻¹ = L⁻ᵀ L⁻¹, column
  /// operations (contiguous, and independent across P's rows, unlike one vector's substitutions)
  template <class Mat>
  void solve_right_in_place(Mat& P) const noexcept {
    const Eigen::Index rows = P.rows();
    double* c[N];  // the columns (contiguous: P column-major)
    for (int i = 0; i < N; ++i) c[i] = P.col(i).data();
    for (int i = 0; i < N; ++i) {  // Z Lᵀ = P
      double* ci = c[i];
      for (int k = 0; k < i; ++k) {
        const double l = L(i, k);
        const double* ck = c[k];
        for (Eigen::Index r = 0; r < rows; ++r) ci[r] -= l * ck[r];
      }
      for (Eigen::Index r = 0; r < rows; ++r) ci[r] *= inv[i];
    }
    for (int i = N - 1; i >= 0; --i) {  // X L = Z
      double* ci = c[i];
      for (int k = i + 1; k < N; ++k) {
        const double l = L(k, i);
        const double* ck = c[k];
        for (Eigen::Index r = 0; r < rows; ++r) ci[r] -= l * ck[r];
      }
      for (Eigen::Index r = 0; r < rows; ++r) ci[r] *= inv[i];
    }
  }
};

/// The same for an m × m matrix, m ≤ the size given to resize() (the joint space; the storage
/// is sized at setup). A is read through A(i, j), i ≥ j, so a gathered sub-matrix needs no copy.
struct JointCholesky {
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> L;
  Eigen::VectorXd inv;  // 1 / L_jj
  int n = 0;

  void resize(int max_size) {  ///< setup (allocates)
    L.setZero(max_size, max_size);
    inv.setZero(max_size);
  }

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
      const double r = inv[j] = 1.0 / ljj;
      for (int i = j + 1; i < n; ++i) {
        const double* Li = &L(i, 0);
        double s = A(i, j);
        for (int k = 0; k < j; ++k) s -= Li[k] * Lj[k];
        L(i, j) = s * r;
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
      b[i] = s * inv[i];
    }
    for (int i = n - 1; i >= 0; --i) {
      double s = b[i];
      for (int k = i + 1; k < n; ++k) s -= L(k, i) * b[k];
      b[i] = s * inv[i];
    }
  }
};

}  // namespace mpic::detail
