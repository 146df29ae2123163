// mpic (internal): the state of the dual active-set solver that both factorizations share, and
// the kernels on it that do not depend on the factorization (src/qp/dual_active_set.cpp).
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "mpic/qp/qp_solver.hpp"
#include "mpic/detail/row_structure.hpp"

namespace mpic::detail {

constexpr double kDasInf = std::numeric_limits<double>::infinity();

// Small problems (n ≤ kDasSmall, e.g. H = 5 per axis) use plain loops for the products of the
// iterations: there the call overhead of the library kernels is comparable to the arithmetic;
// larger ones use Eigen's vectorized kernels (dot products do not vectorize as plain loops).
constexpr int kDasSmall = 16;

inline void givens(double a, double b, double& c, double& s, double& h) {
  h = std::sqrt(a * a + b * b);  // the entries are O(1) here; hypot only when that over/underflows
  if (!(h > 1e-150 && h < 1e150)) h = std::hypot(a, b);
  c = a / h;
  s = b / h;
}

// The bounds of one solve, constraint c = bounds first, then rows; side +1 lower, −1 upper.
struct DasBounds {
  const Eigen::VectorXd &lb, &ub, &lbA, &ubA;
  int n;
  double of(int c, int side) const {
    if (c < n) return side > 0 ? lb[c] : ub[c];
    return side > 0 ? lbA[c - n] : ubA[c - n];
  }
};

// The clock of a solve with a Deadline: read before the first iteration and then every
// check_every iterations (see DasState::time_up()).
struct DasBudget {
  bool timed = false, expired = false, have_read = false;
  int every = 1, next_check = 0;
  double last_read = 0.0;
};

// Everything a solve reads and writes apart from the factorization's own factors: the problem
// (P⁻¹, L⁻ᵀ, G and the selection scales), the triangle R with the active set, the work vectors,
// the warm start and the time budget. The factorization policies (factorization_*.hpp) and the
// iterations (dual_active_set_iterations.hpp) work on it.
struct DasState {
  // --- the problem, fixed at setup() (P changes by update_hessian())
  int n_ = 0, nc_ = 0;
  QpSettings settings_;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Gr_;  // G_, row-major
  Eigen::MatrixXd G_;          // nc × n (rows are normalized in ‖·‖ = 1 units via row_scale_)
  RowStructure rows_;          // G z in O(rows) when set (has_rows_)
  RowStructure::Workspace rows_ws_;  // its workspace
  bool has_rows_ = false;
  Eigen::VectorXd sel_bound_, sel_row_, row_tol_;  // 1/‖n‖_{P⁻¹} of each bound and row (selection scale)
  Eigen::MatrixXd Pinv_;       // P⁻¹ (dense: one GEMV per solve for the unconstrained point)
  Eigen::MatrixXd J0_;         // L⁻ᵀ
  Eigen::MatrixXd U_;          // workspace of update_hessian: P = UᵀU

  // --- the active set: R (upper triangular, RᵀR = NₐᵀP⁻¹Nₐ) and its constraints
  Eigen::MatrixXd R_;
  Eigen::VectorXd rinv_;       // 1 / diag(R) (the small triangular solves multiply)
  Eigen::VectorXd d_, step_, r_, u_, gz_, gstep_, tmp_;
  std::vector<int> active_idx_;   // constraint index of active k
  std::vector<signed char> active_side_;  // +1 lower, −1 upper
  std::vector<signed char> is_active_;    // per constraint: 0 / ±1

  // --- the warm start
  int n_warm_ = 0;          // size of the kept active set (0 = cold start)
  int warm_solves_ = 0;     // solves since the last cold start
  int cold_phase_ = 0;      // warm_solves_ after setup() and reset()
  // The drift is small: 200,000 closed-loop warm solves (51,000 active-set changes) at H = 20
  // differ from cold solves by 4e-12 (tests/cpp/test_solver.cpp checks 30,000 to 1e-9).
  static constexpr int kColdEvery = 100000;
  bool warm_start_ = true;

  // --- the solve in progress (iterate()) and its time budget
  Deadline deadline_;
  int qa_ = 0;      // size of the active set
  int iter_ = 0;    // active-set changes so far
  DasBudget budget_;
  // the running average of the time between two clock reads of timed solves [clock units]
  // (time_up(): the next interval is taken as kIntervalMargin × it)
  double interval_avg_ = 0.0;
  static constexpr double kIntervalGain = 0.1, kIntervalMargin = 1.5, kIntervalDecay = 0.995;

  // setup(), first part: sizes, G, P = LLᵀ, J0 = L⁻ᵀ, P⁻¹ (throws on bad input)
  void setup_problem(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings);
  // setup(), the selection scales of the bounds and the rows' tolerances (sel_row_ sized only)
  void setup_scales();
  // setup(), last part: R, the work vectors and the warm start, empty
  void setup_workspace();
  // update_hessian(), first part: P = UᵀU, J0 = U⁻¹, P⁻¹ and the bounds' selection scales
  bool refactor(const Eigen::MatrixXd& P) noexcept;
  void set_cold_start_phase(int solves);
  void set_row_structure(const RowStructure& s);
  void reset() noexcept {
    n_warm_ = 0;
    warm_solves_ = cold_phase_;
  }
  QpWarmStart warm_start() const noexcept;
  // the active set of w copied as the kept one (false: other sizes); the caller re-imposes it
  bool take_warm_start(const QpWarmStart& w) noexcept;
  double cut_read() const noexcept {
    return budget_.expired && budget_.have_read ? budget_.last_read : std::numeric_limits<double>::quiet_NaN();
  }
  bool sizes_ok(const Eigen::VectorXd& lb, const Eigen::VectorXd& ub, const Eigen::VectorXd& lbA,
                const Eigen::VectorXd& ubA) const {
    return lb.size() == n_ && ub.size() == n_ && lbA.size() == nc_ && ubA.size() == nc_;
  }
  // the clock read of the time budget (dual_active_set.cpp)
  bool time_up() noexcept;

  // constraint normal of constraint c (bounds first, then rows) times v
  double dot_normal(int c, const Eigen::VectorXd& v) const {
    if (c < n_) return v[c];
    if (n_ > kDasSmall) return Gr_.row(c - n_).dot(v);
    const double* g = Gr_.data() + static_cast<std::ptrdiff_t>(c - n_) * n_;
    double s = 0.0;
    for (int i = 0; i < n_; ++i) s += g[i] * v[i];
    return s;
  }
  void g_times(const Eigen::VectorXd& v, Eigen::VectorXd& out) {
    if (has_rows_ && n_ > kDasSmall) {
      rows_.apply(v, out, rows_ws_);  // O(rows): the recursion's fixed cost only pays off for larger n
    } else if (n_ <= kDasSmall) {
      // column by column (G_ is column-major): n vectorizable axpys of length nc
      for (int r = 0; r < nc_; ++r) out[r] = 0.0;
      for (int i = 0; i < n_; ++i) {
        const double a = v[i];
        if (a == 0.0) continue;
        const double* g = G_.data() + static_cast<std::ptrdiff_t>(i) * nc_;
        for (int r = 0; r < nc_; ++r) out[r] += a * g[r];
      }
    } else {
      out.noalias() = G_ * v;
    }
  }
  void r_solve(int qa, Eigen::VectorXd& v) const {
    // v ← R⁻¹ v (R upper triangular, qa × qa)
    if (qa > kDasSmall) {
      R_.topLeftCorner(qa, qa).triangularView<Eigen::Upper>().solveInPlace(v.head(qa));
      return;
    }
    // the newest unknown, v[i+1], enters the sum last: the older terms are summed while it is
    // computed, so the critical path is one multiply-add and one multiply per row
    for (int i = qa - 1; i >= 0; --i) {
      double s = v[i];
      for (int j = qa - 1; j > i; --j) s -= R_(i, j) * v[j];
      v[i] = s * rinv_[i];
    }
  }
  void rt_solve(int qa, Eigen::VectorXd& v) const {
    // v ← R⁻ᵀ v (column j of R is contiguous: the dot products run down the columns)
    if (qa > kDasSmall) {
      R_.topLeftCorner(qa, qa).triangularView<Eigen::Upper>().transpose().solveInPlace(v.head(qa));
      return;
    }
    for (int i = 0; i < qa; ++i) {
      const double* col = R_.data() + static_cast<std::ptrdiff_t>(i) * n_;
      double s = v[i];
      for (int j = 0; j < i; ++j) s -= col[j] * v[j];
      v[i] = s * rinv_[i];
    }
  }
  // Rows col, col+1 of R (columns col..qa−2) rotated so that R(col+1, col) = 0; false when it
  // already is (no rotation).
  bool rotate_r_rows(int col, int qa, double& c, double& s) {
    const double a = R_(col, col), b = R_(col + 1, col);
    if (b == 0.0) return false;
    double h;
    givens(a, b, c, s, h);
    for (int cc = col; cc < qa - 1; ++cc) {
      const double r1 = R_(col, cc), r2 = R_(col + 1, cc);
      R_(col, cc) = c * r1 + s * r2;
      R_(col + 1, cc) = -s * r1 + c * r2;
    }
    R_(col + 1, col) = 0.0;
    return true;
  }
};

}  // namespace mpic::detail
