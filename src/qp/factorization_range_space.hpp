// mpic (internal): the range-space factorization of the dual active-set solver
// (QpFactorization::kRangeSpace). It keeps R alone (RᵀR = NₐᵀP⁻¹Nₐ) and reads two tables made at
// setup, W = L⁻¹N and V = P⁻¹N for every constraint normal (bounds, then rows): step 2a is
// O(n·q + rows) with q active constraints, a drop rotates R only (docs/theory.md, 8.8).
//
// The policy interface is the one of NullSpaceFactorization (factorization_null_space.hpp).
#pragma once

#include <cmath>
#include <string>

#include "qp/das_state.hpp"
#include "validate.hpp"

namespace mpic::detail {

class RangeSpaceFactorization {
 public:
  static constexpr QpFactorization kind = QpFactorization::kRangeSpace;
  // the largest tables of this form
  static constexpr double kMaxBytes = 64.0 * 1024 * 1024;

  void check_size(const DasState& s) const {
    const double table_bytes = 2.0 * 8.0 * s.n_ * static_cast<double>(s.n_ + s.nc_);
    if (table_bytes > kMaxBytes)
      fail("qp: factorization = range space needs " + std::to_string(table_bytes / (1024.0 * 1024.0)) +
           " MB of tables (2 n (n + rows) doubles), more than the " +
           std::to_string(kMaxBytes / (1024.0 * 1024.0)) + " MB allowed: use the null space");
  }
  void allocate(const DasState& s) {
    const int n = s.n_, nc = s.nc_;
    W_.resize(n, n + nc);
    V_.resize(n, n + nc);
    wnorm2_.resize(n + nc);
    a_.resize(n);
    res_.resize(n);
    xunc_.resize(n);
  }
  // setup() and update_hessian(): the tables, and from them the rows' selection scales
  void row_scales_setup(DasState& s) { build_tables(s); }
  void row_scales_update(DasState& s) { build_tables(s); }

  // R alone represents the active set: nothing to reset
  void reset_basis(const DasState&) {}
  void cold_start(const DasState&) {}
  // the solve's unconstrained minimizer, for polish()
  void begin_solve(const Eigen::VectorXd& x) { xunc_ = x; }
  // an optimal end: the solution recomputed on the final active set (polish)
  void finish_optimal(DasState& s, const DasBounds& b, Eigen::VectorXd& x) {
    if (s.qa_ > 0) polish(s, b, x);
  }

  // d₁ = R⁻ᵀNₐᵀP⁻¹n⁺ and ‖d₂‖² for re-adding constraint c (side) to the qa active ones
  void readd_direction(DasState& s, int c, signed char side, int qa) {
    s.qa_ = qa;
    directions_of(s, c, side, false, false);
  }

  // Step 0: x onto the face of the restored active set, J₁w = P⁻¹Nₐ R⁻¹w = Vₐu (u in u_)
  void move_to_face(const DasState& s, Eigen::VectorXd& x) const {
    for (int j = 0; j < s.qa_; ++j) x.noalias() += (s.u_[j] * s.active_side_[j]) * V_.col(s.active_idx_[j]);
  }

  // Step 2a (a = NₐᵀP⁻¹n⁺ in a_ already when d_ready)
  void directions(DasState& s, int p, double sign, bool d_ready) { directions_of(s, p, sign, d_ready, true); }
  // Step 2b: the primal curvature ‖d₂‖² and ‖d‖² = n⁺ᵀP⁻¹n⁺
  double curvature(const DasState&, int, double) const { return dn2_; }
  double normal_norm2(const DasState&, int p) const { return wnorm2_[p]; }

  // Step 2c, an add: R's new column [d₁; ‖d₂‖] (directions): RᵀR gains the row and column of n⁺
  bool add_constraint(DasState& s, int qa) {
    const double rd = std::sqrt(dn2_);
    if (!(rd > s.settings_.zero_tol)) return false;  // linearly dependent
    s.R_.col(qa).head(qa) = s.d_.head(qa);
    s.R_(qa, qa) = rd;
    s.rinv_[qa] = 1.0 / rd;
    return true;
  }
  // Step 2c, a drop (R's columns already shifted left from k): R's rows rotated back to a
  // triangle; a = NₐᵀP⁻¹n⁺ loses entry k
  void drop_rotations(DasState& s, int k, int qa, bool /*rotate_d*/) {
    for (int col = k; col < qa - 1; ++col) a_[col] = a_[col + 1];
    double c, sn;
    for (int col = k; col < qa - 1; ++col) s.rotate_r_rows(col, qa, c, sn);
  }

 private:
  // The tables W = L⁻¹N and V = P⁻¹N of every normal (bounds, then rows) from J0_ = L⁻ᵀ and
  // Pinv_, with wnorm2_ = ‖W_c‖² and the selection scales
  void build_tables(DasState& s) noexcept {
    const int n = s.n_, nc = s.nc_;
    // bounds: L⁻¹e_i = row i of J0 = L⁻ᵀ, P⁻¹e_i = column i of P⁻¹
    for (int i = 0; i < n; ++i) {
      W_.col(i) = s.J0_.row(i).transpose();
      V_.col(i) = s.Pinv_.col(i);
    }
    for (int j = 0; j < nc; ++j) {  // rows: L⁻¹g_j = J0ᵀg_j, P⁻¹g_j
      W_.col(n + j).noalias() = s.J0_.transpose() * s.Gr_.row(j).transpose();
      V_.col(n + j).noalias() = s.Pinv_ * s.Gr_.row(j).transpose();
    }
    for (int c = 0; c < n + nc; ++c) wnorm2_[c] = W_.col(c).squaredNorm();
    for (int j = 0; j < nc; ++j) {
      const double nn = std::sqrt(wnorm2_[n + j]);
      s.sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
    }
  }

  // Step 2a in range space, for the normal n⁺ = sgn·N_p against the qa_ active ones (signed
  // columns Nₐ): a = NₐᵀP⁻¹n⁺ (in a_ already when a_ready), d₁ = R⁻ᵀa (d_[0..qa)), r = R⁻¹d₁
  // (r_), res = L⁻¹n⁺ − Wₐr with dn2_ = ‖res‖² = ‖d₂‖² (re-projected once when the
  // projection cancelled more than a digit), and, with want_step, step = P⁻¹n⁺ − Vₐr
  void directions_of(DasState& s, int p, double sgn, bool a_ready, bool want_step) {
    const int qa = s.qa_;
    const auto& idx = s.active_idx_;
    const auto& side = s.active_side_;
    const auto wp = W_.col(p);
    if (!a_ready)
      for (int j = 0; j < qa; ++j) a_[j] = (sgn * side[j]) * W_.col(idx[j]).dot(wp);
    for (int j = 0; j < qa; ++j) s.d_[j] = a_[j];
    s.rt_solve(qa, s.d_);  // d₁ = R⁻ᵀa (= J₁ᵀn⁺ of the null-space form)
    for (int j = 0; j < qa; ++j) s.r_[j] = s.d_[j];
    s.r_solve(qa, s.r_);  // r = R⁻¹d₁
    res_ = sgn * wp;
    for (int j = 0; j < qa; ++j) res_.noalias() -= (s.r_[j] * side[j]) * W_.col(idx[j]);
    dn2_ = res_.squaredNorm();
    if (qa > 0 && dn2_ < 1e-2 * wnorm2_[p]) {
      // the projection cancelled more than a digit: project the residual once more (classical
      // Gram–Schmidt twice, which is as accurate as an orthogonal factorization)
      for (int j = 0; j < qa; ++j) s.tmp_[j] = side[j] * W_.col(idx[j]).dot(res_);
      s.rt_solve(qa, s.tmp_);
      for (int j = 0; j < qa; ++j) s.d_[j] += s.tmp_[j];
      s.r_solve(qa, s.tmp_);
      for (int j = 0; j < qa; ++j) {
        s.r_[j] += s.tmp_[j];
        res_.noalias() -= (s.tmp_[j] * side[j]) * W_.col(idx[j]);
      }
      dn2_ = res_.squaredNorm();
    }
    if (!want_step) return;
    s.step_ = sgn * V_.col(p);  // P⁻¹n⁺ − Vₐr = J₂J₂ᵀn⁺
    for (int j = 0; j < qa; ++j) s.step_.noalias() -= (s.r_[j] * side[j]) * V_.col(idx[j]);
  }

  // the solution recomputed on the final active set from x_unc (no drift of the iterations):
  // x = x_unc + Vₐu with RᵀR u = b − Nₐᵀx_unc, then one correction from the new residual (the
  // corrected seminormal equations: as accurate as the orthogonal form, O(n·q))
  void polish(DasState& s, const DasBounds& b, Eigen::VectorXd& x) {
    const int qa = s.qa_;
    x = xunc_;
    for (int j = 0; j < qa; ++j) s.u_[j] = 0.0;
    for (int round = 0; round < 2; ++round) {
      for (int j = 0; j < qa; ++j) {
        const int c = s.active_idx_[j];
        s.tmp_[j] = s.active_side_[j] * (b.of(c, s.active_side_[j]) - s.dot_normal(c, x));
      }
      s.rt_solve(qa, s.tmp_);
      s.r_solve(qa, s.tmp_);
      for (int j = 0; j < qa; ++j) {
        s.u_[j] += s.tmp_[j];
        x.noalias() += (s.tmp_[j] * s.active_side_[j]) * V_.col(s.active_idx_[j]);
      }
    }
  }

  Eigen::MatrixXd W_, V_;      // n × (n + nc): L⁻¹N_c and P⁻¹N_c, column c = constraint c
  Eigen::VectorXd wnorm2_;     // ‖W_c‖² = N_cᵀP⁻¹N_c
  Eigen::VectorXd a_, res_;    // the directions' a = NₐᵀP⁻¹n⁺ and residual L⁻¹n⁺ − Wₐr
  Eigen::VectorXd xunc_;       // the solve's unconstrained minimizer (polish)
  double dn2_ = 0.0;           // ‖res‖², the primal curvature
};

}  // namespace mpic::detail
