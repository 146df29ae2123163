#include "mpic/condensed.hpp"

#include <algorithm>

#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

CondensedProblem::CondensedProblem(const Impedance& imp, const Limits& lim, double dt, int horizon,
                                   const MatrixXd& weight, double soft_linear, double soft_quadratic,
                                   int lookahead)
    : m_(imp.dim()), H_(horizon), model_(imp.dim(), dt), lim_(lim), soft_linear_(soft_linear),
      soft_quadratic_(soft_quadratic) {
  if (horizon < 1) detail::fail("horizon: must be >= 1, got " + std::to_string(horizon));
  if (horizon > 1000) detail::fail("horizon: must be <= 1000, got " + std::to_string(horizon));
  lim.validate(m_);
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  if (weight.size() == 0) {
    R_ = MatrixXd::Identity(m, m);
  } else {
    if (weight.rows() != m || weight.cols() != m)
      detail::fail("weight: wrong size, expected " + std::to_string(m) + "x" + std::to_string(m) + ", got " +
                   std::to_string(weight.rows()) + "x" + std::to_string(weight.cols()));
    detail::check_spd("weight", weight);
    R_ = 0.5 * (weight + weight.transpose());
  }
  K_ = imp.gain();
  const MatrixXd& A = model_.A;
  const MatrixXd& B = model_.B;
  const MatrixXd I = MatrixXd::Identity(m, m);

  // T: u_k = u_{−1} + Σ_{i≤k} Δu_i  (𝓣 of eq. 20 without its leading zero block row)
  T_ = MatrixXd::Zero(nu, nu);
  for (int k = 0; k < H; ++k)
    for (int i = 0; i <= k; ++i) T_.block(k * m, i * m, m, m) = I;

  // Prediction by recursion of eq. 13: x_{k+1} = A x_k + B u_k  (𝓐, 𝓒𝓘, 𝓒𝓣 of eq. 20–21)
  Sx_ = MatrixXd::Zero(n * (H + 1), n);
  Su_ = MatrixXd::Zero(n * (H + 1), m);
  Sdu_ = MatrixXd::Zero(n * (H + 1), nu);
  Sx_.topRows(n) = MatrixXd::Identity(n, n);
  for (int k = 0; k < H; ++k) {
    Sx_.middleRows((k + 1) * n, n) = A * Sx_.middleRows(k * n, n);
    Su_.middleRows((k + 1) * n, n) = A * Su_.middleRows(k * n, n) + B;
    Sdu_.middleRows((k + 1) * n, n) = A * Sdu_.middleRows(k * n, n) + B * T_.middleRows(k * m, m);
  }

  // Stage residuals of eq. 15: e_k = u_k + K x_k − (u^r_k + K x^r_k) = Γ_k Δu + c_k
  Gamma_.resize(nu, nu);
  Ex_.resize(nu, n);
  Eu_.resize(nu, m);
  for (int k = 0; k < H; ++k) {
    Gamma_.middleRows(k * m, m) = T_.middleRows(k * m, m) + K_ * Sdu_.middleRows(k * n, n);
    Ex_.middleRows(k * m, m) = K_ * Sx_.middleRows(k * n, n);
    Eu_.middleRows(k * m, m) = I + K_ * Su_.middleRows(k * n, n);
  }
  Rbar_ = MatrixXd::Zero(nu, nu);
  for (int k = 0; k < H; ++k) Rbar_.block(k * m, k * m, m, m) = R_;
  W_ = Gamma_.transpose() * Rbar_;
  Hc_ = W_ * Gamma_;  // 𝓗 (eq. 22)
  Hc_ = 0.5 * (Hc_ + Hc_.transpose()).eval();

  // 𝓕 (eq. 22): 𝓕θ = Γᵀ R̄ c(θ) with c = [Ex  Eu  −I  −blkdiag(K)] θ
  const int nth = theta_dim();
  MatrixXd E = MatrixXd::Zero(nu, nth);
  E.leftCols(n) = Ex_;
  E.middleCols(n, m) = Eu_;
  E.middleCols(n + m, nu) = -MatrixXd::Identity(nu, nu);
  for (int k = 0; k < H; ++k) E.block(k * m, n + m + nu + k * n, m, n) = -K_;
  Fc_ = W_ * E;
  // eq. 24: Δu = −𝓗⁻¹𝓕θ; the first move only
  Eigen::LLT<MatrixXd> llt(Hc_);
  if (llt.info() != Eigen::Success) detail::fail("internal: condensed Hessian is not positive definite");
  gain24_ = -(llt.solve(Fc_)).topRows(m);

  // Constraint rows of eq. 25, one per (family, axis, step[, side])
  has_du_box_ = lim.has_delta_u();
  struct Fam {
    RowKind kind;
    const VectorXd* lo;
    const VectorXd* hi;
    bool soft;
  };
  const Fam fams[3] = {{RowKind::kVelocity, &lim.velocity_min, &lim.velocity_max, lim.soft_velocity},
                       {RowKind::kPosition, &lim.position_min, &lim.position_max, lim.soft_position},
                       {RowKind::kAcceleration, &lim.acceleration_min, &lim.acceleration_max, false}};
  std::vector<VectorXd> phys;  // physical rows over Δu
  std::vector<VectorXd> offx, offu;
  std::vector<double> lo_v, hi_v;
  // Look-ahead stages H+1..H+L with the last planned input held (Δu_k = 0 for k ≥ H), on which
  // the position and velocity bounds are imposed too (every `stride`-th stage): they let a short
  // horizon see that, under a Δu (jerk) box, braking must start early, which keeps the closed
  // loop stable near position bounds instead of hitting them too fast and winding up the slack.
  const int L = std::max(0, lookahead), Hc = H + L;
  MatrixXd Sx_e = MatrixXd::Zero(n * (Hc + 1), n), Su_e = MatrixXd::Zero(n * (Hc + 1), m),
           Sdu_e = MatrixXd::Zero(n * (Hc + 1), nu);
  Sx_e.topRows(n * (H + 1)) = Sx_;
  Su_e.topRows(n * (H + 1)) = Su_;
  Sdu_e.topRows(n * (H + 1)) = Sdu_;
  for (int k = H; k < Hc; ++k) {
    Sx_e.middleRows((k + 1) * n, n) = A * Sx_e.middleRows(k * n, n);
    Su_e.middleRows((k + 1) * n, n) = A * Su_e.middleRows(k * n, n) + B;
    Sdu_e.middleRows((k + 1) * n, n) = A * Sdu_e.middleRows(k * n, n) + B * T_.middleRows((H - 1) * m, m);
  }
  const int stride = std::max(1, (L + 7) / 8);  // at most ~8 look-ahead rows per bound
  for (const Fam& f : fams) {
    for (int i = 0; i < m; ++i) {
      const double lo = (*f.lo)[i], hi = (*f.hi)[i];
      const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
      if (!has_lo && !has_hi) continue;
      const int slack = f.soft ? ns_++ : -1;
      std::vector<int> steps;
      if (f.kind == RowKind::kAcceleration) {
        for (int k = 0; k < H; ++k) steps.push_back(k);
      } else {
        for (int k = 1; k <= H; ++k) steps.push_back(k);
        for (int k = H + stride; k <= Hc; k += stride) steps.push_back(k);
      }
      for (int k : steps) {
        VectorXd a, ox, ou;
        if (f.kind == RowKind::kAcceleration) {
          a = T_.row(k * m + i).transpose();
          ox = VectorXd::Zero(n);
          ou = VectorXd::Unit(m, i);
        } else {
          const int r = k * n + (f.kind == RowKind::kPosition ? m : 0) + i;
          a = Sdu_e.row(r).transpose();
          ox = Sx_e.row(r).transpose();
          ou = Su_e.row(r).transpose();
        }
        const double scale = 1.0 / a.norm();
        auto push = [&](int side) {
          rows_.push_back({f.kind, i, k, slack, side, scale});
          phys.push_back(a);
          offx.push_back(ox);
          offu.push_back(ou);
          lo_v.push_back(lo);
          hi_v.push_back(hi);
        };
        if (slack < 0) {
          push(0);
        } else {
          if (has_lo) push(+1);
          if (has_hi) push(-1);
        }
      }
    }
  }
  const int nr = static_cast<int>(rows_.size()), nv = nu + ns_;
  Gc_ = MatrixXd::Zero(nr, nv);
  row_x0_.resize(nr, n);
  row_u_.resize(nr, m);
  row_lo_.resize(nr);
  row_hi_.resize(nr);
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = rows_[r];
    Gc_.row(r).head(nu) = cr.scale * phys[r].transpose();
    if (cr.slack >= 0) {
      // Slack σ ≥ 0 in "stage-1 Δu units": the physical relaxation is σ·s₁ with s₁ = ∂y_1/∂Δu_0
      // (dt for velocity, dt²/2 for position). One unit of Δu_0 thus buys at most one unit of σ,
      // so the penalty w₁ bounds how far the optimizer departs from the impedance law to reduce
      // an unavoidable violation (no wind-up), while w₁ above the multiplier keeps it exact.
      const double s1 = cr.kind == RowKind::kVelocity ? dt : 0.5 * dt * dt;
      const double coef = cr.scale * s1;
      Gc_(r, nu + cr.slack) = cr.side > 0 ? coef : -coef;  // y + σ s₁ ≥ lb,  y − σ s₁ ≤ ub
    }
    row_x0_.row(r) = offx[r].transpose();
    row_u_.row(r) = offu[r].transpose();
    row_lo_[r] = lo_v[r];
    row_hi_[r] = hi_v[r];
  }
  P_ = MatrixXd::Zero(nv, nv);
  P_.topLeftCorner(nu, nu) = Hc_;
  if (ns_ > 0) P_.bottomRightCorner(ns_, ns_) = soft_quadratic_ * MatrixXd::Identity(ns_, ns_);
}

void CondensedProblem::residual_offset(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                       const RowMatrixXd& u_ref, VectorXd& c) const {
  // c_k = K A^k x0 + (I + K Su_k) u_{−1} − u^r_k − K x^r_k   (eq. 15 with Δu = 0)
  c.noalias() = Ex_ * x0;
  c.noalias() += Eu_ * u_prev;
  for (int k = 0; k < H_; ++k) {
    c.segment(k * m_, m_) -= u_ref.row(k).transpose();
    c.segment(k * m_, m_).noalias() -= K_ * x_ref.row(k).transpose();
  }
}

void CondensedProblem::linear_term(const VectorXd& c, VectorXd& q) const {
  q.head(n_du()).noalias() = W_ * c;  // 𝓕θ = Γᵀ R̄ c(θ)   (eq. 22–23)
  if (ns_ > 0) q.tail(ns_).setConstant(soft_linear_);
}

void CondensedProblem::bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub, VectorXd& lbA,
                              VectorXd& ubA) const {
  const int nu = n_du();
  for (int k = 0; k < H_; ++k) {
    lb.segment(k * m_, m_) = lim_.delta_u_min;
    ub.segment(k * m_, m_) = lim_.delta_u_max;
  }
  if (ns_ > 0) {
    lb.tail(ns_).setZero();
    ub.tail(ns_).setConstant(kInf);
  }
  (void)nu;
  const int nr = n_rows();
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = rows_[r];
    const double off = row_x0_.row(r).dot(x0) + row_u_.row(r).dot(u_prev);  // free response (eq. 25: Ω[x0; u_{−1}])
    lbA[r] = (cr.side >= 0 && std::isfinite(row_lo_[r])) ? cr.scale * (row_lo_[r] - off) : -kInf;
    ubA[r] = (cr.side <= 0 && std::isfinite(row_hi_[r])) ? cr.scale * (row_hi_[r] - off) : kInf;
  }
}

double CondensedProblem::row_value(int r, const VectorXd& x0, const VectorXd& u_prev, const VectorXd& z) const {
  const ConstraintRow& cr = rows_[r];
  return Gc_.row(r).head(n_du()).dot(z.head(n_du())) / cr.scale + row_x0_.row(r).dot(x0) + row_u_.row(r).dot(u_prev);
}

double CondensedProblem::max_violation(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& z,
                                       bool soft_only) const {
  double worst = 0.0;
  for (int r = 0; r < n_rows(); ++r) {
    if (soft_only && rows_[r].slack < 0) continue;
    const double v = row_value(r, x0, u_prev, z);
    worst = std::max(worst, std::max(row_lo_[r] - v, v - row_hi_[r]));
  }
  return worst;
}

void CondensedProblem::predict(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& du,
                               RowMatrixXd& x_pred) const {
  const int n = 3 * m_;
  for (int k = 1; k <= H_; ++k) {
    auto row = x_pred.row(k - 1).transpose();
    row.noalias() = Sx_.middleRows(k * n, n) * x0;
    row.noalias() += Su_.middleRows(k * n, n) * u_prev;
    row.noalias() += Sdu_.middleRows(k * n, n) * du.head(n_du());
  }
}

VectorXd CondensedProblem::theta(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                 const RowMatrixXd& u_ref) const {
  const int n = 3 * m_, nu = n_du();
  VectorXd th(theta_dim());
  th.head(n) = x0;
  th.segment(n, m_) = u_prev;
  for (int k = 0; k < H_; ++k) {
    th.segment(n + m_ + k * m_, m_) = u_ref.row(k).transpose();
    th.segment(n + m_ + nu + k * n, n) = x_ref.row(k).transpose();
  }
  return th;
}

}  // namespace mpic
