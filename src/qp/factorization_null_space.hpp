// mpic (internal): the null-space factorization of the dual active-set solver (the default,
// QpFactorization::kNullSpace). G–I's factors J (n × n, J Jᵀ = P⁻¹, J₁R = P⁻¹Nₐ) and R: an add
// is one Householder reflection of J₂ = J[:, q:], a drop Givens rotations of R's rows and J's
// columns, O(n²) each (Goldfarb & Idnani, Math. Programming 27, 1983, sec. 3).
//
// A factorization policy gives the iterations (dual_active_set_iterations.hpp) what depends on
// how the active set is represented; every function takes the shared state s (das_state.hpp).
#pragma once

#include <cmath>
#include <cstddef>

#include "qp/das_state.hpp"

namespace mpic::detail {

class NullSpaceFactorization {
 public:
  static constexpr QpFactorization kind = QpFactorization::kNullSpace;

  // setup(): the tables this form needs (none but J) fit any size
  void check_size(const DasState&) const {}
  void allocate(const DasState& s) {
    J_ = s.J0_;
    j_rotated_ = false;
    hv_.resize(s.n_);
    hw_.resize(s.n_);
  }
  // setup(): 1/‖L⁻¹ g_j‖ of each row (the selection scale, see DasState::setup_scales)
  void row_scales_setup(DasState& s) const {
    if (s.nc_ == 0) return;
    const Eigen::MatrixXd GJ = s.G_ * s.J0_;  // row j: (L⁻¹ g_j)ᵀ, ‖·‖² = g_jᵀ P⁻¹ g_j
    for (int j = 0; j < s.nc_; ++j) {
      const double nn = GJ.row(j).norm();
      s.sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
    }
  }
  // update_hessian(): the same scales without a temporary, (L⁻¹ g)_i = Σ_{k ≤ i} J0(k, i) g_k
  void row_scales_update(DasState& s) const {
    for (int j = 0; j < s.nc_; ++j) {
      const auto g = s.Gr_.row(j);
      double nn = 0.0;
      for (int i = 0; i < s.n_; ++i) {
        const double v = s.J0_.col(i).head(i + 1).dot(g.head(i + 1).transpose());
        nn += v * v;
      }
      nn = std::sqrt(nn);
      s.sel_row_[j] = nn > 0 ? 1.0 / nn : 0.0;
    }
  }

  // J = J0 before the kept active set is re-added (reimpose_active_set)
  void reset_basis(const DasState& s) {
    J_ = s.J0_;
    j_rotated_ = false;
  }
  // a cold solve: back to J0 = L⁻ᵀ (any J with J Jᵀ = P⁻¹ would do for an empty active set,
  // but the reset bounds the round-off drift of the rotations); skipped when J is untouched
  void cold_start(const DasState& s) {
    if (!j_rotated_) return;
    J_ = s.J0_;
    j_rotated_ = false;
  }
  // the solve's unconstrained minimizer: not needed by this form
  void begin_solve(const Eigen::VectorXd&) {}
  // an optimal end: the iterate is already exact on its face
  void finish_optimal(DasState&, const DasBounds&, Eigen::VectorXd&) {}

  // d = Jᵀn⁺ for re-adding constraint c (side) to the qa active ones
  void readd_direction(DasState& s, int c, signed char side, int /*qa*/) const { jt_times_normal(s, c, side, s.d_); }

  // Step 0: x onto the face of the restored active set, x ← x + J₁w (w = R⁻ᵀ(b − Nₐᵀx) in tmp_)
  void move_to_face(DasState& s, Eigen::VectorXd& x) const {
    j_times(s, 0, s.qa_, s.tmp_, 0, s.step_);
    for (int i = 0; i < s.n_; ++i) x[i] += s.step_[i];
  }

  // Step 2a: the primal direction step_ = J₂J₂ᵀn⁺ and the dual direction r_ = R⁻¹J₁ᵀn⁺ (d_ = Jᵀn⁺)
  void directions(DasState& s, int p, double sign, bool d_ready) const {
    const int qa = s.qa_;
    if (!d_ready) jt_times_normal(s, p, sign, s.d_);
    j_times(s, qa, s.n_ - qa, s.d_, qa, s.step_);
    if (qa > 0) {
      for (int j = 0; j < qa; ++j) s.r_[j] = s.d_[j];
      s.r_solve(qa, s.r_);
    }
  }
  // Step 2b: the primal curvature n⁺ᵀ step = ‖d₂‖² and ‖d‖² = n⁺ᵀP⁻¹n⁺ (its scale)
  double curvature(const DasState& s, int p, double sign) const { return sign * s.dot_normal(p, s.step_); }
  double normal_norm2(const DasState& s, int /*p*/) const { return s.d_.squaredNorm(); }

  // Step 2c, an add: an orthogonal Q with Qᵀ d₂ = ‖d₂‖ e₁ (d = Jᵀ n⁺, d₂ = d[qa:]), applied to the
  // columns of J₂ = J[:, qa:]: J₂ ← J₂ Q keeps J Jᵀ = P⁻¹ and makes d[qa+1:] = 0 (G–I, sec. 3). Q
  // is one Householder reflection, I − τ v vᵀ: a product and a rank-one update, 4n(n−qa) flops.
  bool add_constraint(DasState& s, int qa) {
    const int n = s.n_;
    const int m2 = n - qa;
    Eigen::VectorXd& d = s.d_;
    const double alpha = d[qa];
    const double sigma = m2 > 1 ? d.tail(m2 - 1).squaredNorm() : 0.0;
    if (sigma > 0.0) {
      const double nrm = std::sqrt(alpha * alpha + sigma);
      const double beta = alpha >= 0.0 ? -nrm : nrm;  // v₀ = α − β has no cancellation
      hv_.head(m2) = d.tail(m2);
      hv_[0] = alpha - beta;
      const double tau = 2.0 / (hv_[0] * hv_[0] + sigma);
      j_times(s, qa, m2, hv_, 0, hw_);
      for (int i = 0; i < n; ++i) hw_[i] *= tau;
      if (n > kDasSmall)
        J_.rightCols(m2).noalias() -= hw_ * hv_.head(m2).transpose();
      else
        for (int j = 0; j < m2; ++j) {
          const double a = hv_[j];
          if (a == 0.0) continue;
          double* col = J_.data() + static_cast<std::ptrdiff_t>(qa + j) * n;
          for (int i = 0; i < n; ++i) col[i] -= a * hw_[i];
        }
      d.tail(m2).setZero();
      d[qa] = beta;
      j_rotated_ = true;
    }
    if (d[qa] < 0.0) {  // R's diagonal stays positive
      d[qa] = -d[qa];
      J_.col(qa) *= -1.0;
      j_rotated_ = true;
    }
    if (std::abs(d[qa]) <= s.settings_.zero_tol) return false;  // linearly dependent (cannot happen after a full step)
    s.R_.col(qa).head(qa + 1) = d.head(qa + 1);
    s.rinv_[qa] = 1.0 / d[qa];
    return true;
  }

  // Step 2c, a drop (R's columns already shifted left from k): R's rows rotated back to a
  // triangle, with J's columns (and d = Jᵀn⁺ when rotate_d) by the same rotations
  void drop_rotations(DasState& s, int k, int qa, bool rotate_d) {
    for (int col = k; col < qa - 1; ++col) {
      double c, sn;
      if (!s.rotate_r_rows(col, qa, c, sn)) continue;
      j_rotated_ = true;
      // columns (col, col+1) of J: x₁ ← c x₁ + s x₂, x₂ ← −s x₁ + c x₂ (vectorized by Eigen)
      J_.applyOnTheRight(col, col + 1, Eigen::JacobiRotation<double>(c, -sn));
      if (rotate_d) {  // d = Jᵀ n⁺ follows J: the same rotation of its entries (col, col+1)
        const double d1 = s.d_[col], d2 = s.d_[col + 1];
        s.d_[col] = c * d1 + sn * d2;
        s.d_[col + 1] = -sn * d1 + c * d2;
      }
    }
  }

 private:
  // d = sign · Jᵀ n_c
  void jt_times_normal(const DasState& s, int c, double sign, Eigen::VectorXd& d) const {
    const int n = s.n_;
    if (c < n) {
      for (int j = 0; j < n; ++j) d[j] = sign * J_(c, j);
    } else if (n > kDasSmall) {
      d.noalias() = J_.transpose() * s.Gr_.row(c - n).transpose();
      d *= sign;
    } else {
      const double* g = s.Gr_.data() + static_cast<std::ptrdiff_t>(c - n) * n;
      for (int j = 0; j < n; ++j) {
        const double* col = J_.data() + static_cast<std::ptrdiff_t>(j) * n;
        double sum = 0.0;
        for (int i = 0; i < n; ++i) sum += col[i] * g[i];
        d[j] = sign * sum;
      }
    }
  }
  // out = J[:, first:first+count] w[w0:w0+count]
  void j_times(const DasState& s, int first, int count, const Eigen::VectorXd& w, int w0, Eigen::VectorXd& out) const {
    const int n = s.n_;
    if (n > kDasSmall) {
      out.noalias() = J_.middleCols(first, count) * w.segment(w0, count);
      return;
    }
    for (int i = 0; i < n; ++i) out[i] = 0.0;
    for (int j = 0; j < count; ++j) {
      const double a = w[w0 + j];
      if (a == 0.0) continue;
      const double* col = J_.data() + static_cast<std::ptrdiff_t>(first + j) * n;
      for (int i = 0; i < n; ++i) out[i] += a * col[i];
    }
  }

  Eigen::MatrixXd J_;          // columns orthonormal in the P metric: J Jᵀ = P⁻¹
  Eigen::VectorXd hv_, hw_;    // the reflection's vector and J₂v
  bool j_rotated_ = false;     // J_ differs from J0_ (rotations since the last reset to J0_)
};

}  // namespace mpic::detail
