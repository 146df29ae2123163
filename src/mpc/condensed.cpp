// mpic: the condensed problem's matrices (paper eq. 15–24): the prediction (eq. 20–21), the
// stage residuals and the cost (eq. 15, 22–23), the unconstrained gain (eq. 24), and their
// online update with the impedance. The rows of eq. 25: condensed_rows.cpp and rows/; their
// values per tick: condensed_bounds.cpp; the rollouts: condensed_rollout.cpp.
#include "mpic/mpc/condensed.hpp"

#include <algorithm>
#include <cmath>

#include "condensed_caches.hpp"
#include "qp/dense_kernels.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

CondensedProblem::CondensedProblem(const Impedance& imp, const Limits& lim, const CondensedSettings& settings)
    : m_(imp.dim()), H_(settings.horizon), model_(imp.dim(), settings.dt), lim_(lim),
      soft_linear_(settings.soft_penalty_linear), soft_quadratic_(settings.soft_penalty_quadratic),
      cache_(std::make_unique<detail::CondensedCaches>()) {
  const int horizon = settings.horizon, lookahead = settings.lookahead_steps;
  const MatrixXd& weight = settings.weight;
  if (horizon < 1) detail::fail("horizon: must be >= 1, got " + std::to_string(horizon));
  if (horizon > 1000) detail::fail("horizon: must be <= 1000, got " + std::to_string(horizon));
  lim.validate(m_);
  set_weight(weight);
  K_ = imp.gain();
  build_prediction();
  allocate_gain_terms();
  if (!build_gain_terms()) detail::fail("internal: condensed Hessian is not positive definite");
  build_rows(lim, std::max(0, lookahead));
  build_offsets();
  const int nu = n_du(), nv = n_var();
  P_ = MatrixXd::Zero(nv, nv);  // P = blkdiag(𝓗, w₂ I)
  P_.topLeftCorner(nu, nu) = Hc_;
  if (ns_ > 0) P_.bottomRightCorner(ns_, ns_) = soft_quadratic_ * MatrixXd::Identity(ns_, ns_);
}

void CondensedProblem::set_weight(const MatrixXd& weight) {
  const int m = m_;
  if (weight.size() == 0) {
    R_ = MatrixXd::Identity(m, m);
    return;
  }
  if (weight.rows() != m || weight.cols() != m)
    detail::fail("weight: wrong size, expected " + std::to_string(m) + "x" + std::to_string(m) + ", got " +
                 std::to_string(weight.rows()) + "x" + std::to_string(weight.cols()));
  detail::check_spd("weight", weight);
  R_ = 0.5 * (weight + weight.transpose());
}

void CondensedProblem::build_prediction() {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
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
}

void CondensedProblem::allocate_gain_terms() {
  // the stage residuals of eq. 15 and the cost of eq. 22–24 (filled by build_gain_terms)
  const int m = m_, H = H_, n = 3 * m, nu = m * H, nth = theta_dim();
  Gamma_.setZero(nu, nu);
  Ex_.setZero(nu, n);
  Eu_.setZero(nu, m);
  Rbar_ = MatrixXd::Zero(nu, nu);
  for (int k = 0; k < H; ++k) Rbar_.block(k * m, k * m, m, m) = R_;
  W_.setZero(nu, nu);
  Wt_.setZero(nu, nu);
  Hc_.setZero(nu, nu);
  Fc_.setZero(nu, nth);
  gain24_.setZero(m, nth);
  hc_l_.setZero(nu, nu);
  x24_.setZero(nu, m);
  cache_->rollout.kdiag.setZero(3 * m);
  K_old_ = K_;
}

CondensedProblem::~CondensedProblem() = default;
CondensedProblem::CondensedProblem(CondensedProblem&&) noexcept = default;
CondensedProblem& CondensedProblem::operator=(CondensedProblem&&) noexcept = default;

void CondensedProblem::build_rollout_caches() noexcept {
  const int m = m_;
  detail::RolloutCache& rc = cache_->rollout;
  // a diagonal gain K = [diag(k_v) diag(k_p) diag(k_f)] (diagonal M_v, D_v, K_v)
  rc.k_diag = m > 1;
  rc.kdiag.setZero();
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < 3 * m; ++j) {
      if (j % m == i) rc.kdiag[(j / m) * m + i] = K_(i, j);
      else if (K_(i, j) != 0.0) rc.k_diag = false;
    }
  if (m == 1) {
    const double dt = model_.dt;
    const double kv = K_(0, 0), kp = K_(0, 1), h2 = 0.5 * dt * dt;
    const double a11 = 1.0 - dt * kv, a12 = -dt * kp, a21 = dt - h2 * kv, a22 = 1.0 - h2 * kp;
    rc.acl[0] = a11;  // A_cl: (v, p) under u = c − k_v v − k_p p on eq. 13
    rc.acl[1] = a12;
    rc.acl[2] = a21;
    rc.acl[3] = a22;
    rc.b11 = a11 * a11 + a12 * a21;  // A_cl²
    rc.b12 = a11 * a12 + a12 * a22;
    rc.b21 = a21 * a11 + a22 * a21;
    rc.b22 = a21 * a12 + a22 * a22;
    rc.e1 = a11 * dt + a12 * h2;     // A_cl b
    rc.e2 = a21 * dt + a22 * h2;
  }
}

bool CondensedProblem::build_gain_terms() noexcept {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  build_rollout_caches();
  // Stage residuals of eq. 15: e_k = u_k + K x_k − (u^r_k + K x^r_k) = Γ_k Δu + c_k
  // (lazy products: coefficient-wise kernels, which allocate no blocking workspace)
  for (int k = 0; k < H; ++k) {
    Gamma_.middleRows(k * m, m) = T_.middleRows(k * m, m);
    Gamma_.middleRows(k * m, m).noalias() += K_.lazyProduct(Sdu_.middleRows(k * n, n));
    Ex_.middleRows(k * m, m).noalias() = K_.lazyProduct(Sx_.middleRows(k * n, n));
    Eu_.middleRows(k * m, m).setIdentity();
    Eu_.middleRows(k * m, m).noalias() += K_.lazyProduct(Su_.middleRows(k * n, n));
  }
  // Γᵀ R̄ and 𝓗 = Γᵀ R̄ Γ from the structure: R̄ is block diagonal, and Γ is block lower
  // triangular (x_k depends on Δu_0..Δu_{k−1}, u_k on Δu_0..Δu_k), so that
  //   (R̄Γ) block row k = R Γ_k,   𝓗(a, b) = Σ_{r ≥ first row of b's block} (R̄Γ)(r, a) Γ(r, b)
  // for a ≤ b (𝓗 is symmetric): contiguous column dot products, (mH)³/6 flops, no workspace.
  for (int k = 0; k < H; ++k) Wt_.middleRows(k * m, m).noalias() = R_.lazyProduct(Gamma_.middleRows(k * m, m));
  W_ = Wt_.transpose();
  w_upper_ = true;
  for (int j = 0; j < nu && w_upper_; ++j)
    for (int i = j + 1; i < nu; ++i)
      if (W_(i, j) != 0.0) {
        w_upper_ = false;
        break;
      }
  for (int b = 0; b < nu; ++b) {
    const int r0 = (b / m) * m, len = nu - r0;
    for (int a = 0; a <= b; ++a) Hc_(a, b) = Hc_(b, a) = Wt_.col(a).segment(r0, len).dot(Gamma_.col(b).segment(r0, len));
  }
  // 𝓕 (eq. 22): 𝓕θ = Γᵀ R̄ c(θ) with c = [Ex  Eu  −I  −blkdiag(K)] θ
  Fc_.leftCols(n).noalias() = W_.lazyProduct(Ex_);
  Fc_.middleCols(n, m).noalias() = W_.lazyProduct(Eu_);
  Fc_.middleCols(n + m, nu) = -W_;
  for (int k = 0; k < H; ++k)
    Fc_.middleCols(n + m + nu + k * n, n).noalias() = -(W_.middleCols(k * m, m).lazyProduct(K_));
  // eq. 24: Δu = −𝓗⁻¹𝓕θ; the first move only: gain = −([I_m 0] 𝓗⁻¹) 𝓕 = −X ᵀ𝓕, 𝓗 X = [I_m; 0]
  if (!detail::cholesky_upper(hc_l_, Hc_)) return false;  // 𝓗 = Uᵀ U
  x24_.setZero();
  for (int c = 0; c < m; ++c) {
    x24_(c, c) = 1.0;
    detail::cholesky_solve_upper(hc_l_, x24_.col(c));
  }
  gain24_.noalias() = -(x24_.transpose().lazyProduct(Fc_));
  if (P_.rows() == nu + ns_) P_.topLeftCorner(nu, nu) = Hc_;
  return true;
}

void CondensedProblem::refresh() noexcept {
  if (!stale_) return;
  stale_ = false;
  build_gain_terms();
}

bool CondensedProblem::set_impedance(const Impedance& imp, bool defer) noexcept {
  if (imp.dim() != m_) return false;
  K_old_ = K_;
  K_ = imp.gain();
  if (defer) {
    build_rollout_caches();
    stale_ = true;
    return true;
  }
  stale_ = false;
  if (build_gain_terms()) return true;
  K_ = K_old_;  // cannot happen for an SPD impedance (Γ is invertible, R ≻ 0): restore
  build_gain_terms();
  return false;
}

bool CondensedProblem::copy_impedance_terms(const CondensedProblem& from) noexcept {
  if (from.m_ != m_ || from.H_ != H_ || from.R_ != R_ || from.model_.dt != model_.dt) return false;
  K_ = from.K_;
  cache_->rollout = from.cache_->rollout;  // the same sizes: no allocation
  if (from.stale_) {  // its terms are pending: the same terms built here from the same K, R, dt
    stale_ = false;
    return build_gain_terms();
  }
  Gamma_ = from.Gamma_;
  Ex_ = from.Ex_;
  Eu_ = from.Eu_;
  W_ = from.W_;
  Wt_ = from.Wt_;
  w_upper_ = from.w_upper_;
  Hc_ = from.Hc_;
  Fc_ = from.Fc_;
  gain24_ = from.gain24_;
  stale_ = false;
  P_.topLeftCorner(n_du(), n_du()) = Hc_;
  return true;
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
  // 𝓕θ = Γᵀ R̄ c(θ)   (eq. 22–23); Γ is lower triangular with unit diagonal blocks, so with a
  // diagonal R, Γᵀ R̄ is upper triangular and half of the product can be skipped
  if (w_upper_)
    q.head(n_du()).noalias() = W_.triangularView<Eigen::Upper>() * c;
  else
    q.head(n_du()).noalias() = W_ * c;
  if (ns_ > 0) q.tail(ns_).setConstant(soft_linear_);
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
