// A stage-structured (Riccati) primal-dual interior-point method for the MPIC QP: the probe of
// the real-time issue's remaining candidate. Not part of the library: it measures what the
// stage-structured route costs at the safety scenario's sizes (benchmarks/stage_ipm_probe.cpp),
// and tests/cpp/test_stage_ipm.cpp checks that it solves the library's QP.
//
// The condensed QP of mpic::CondensedProblem (eq. 19–23) is written back as the optimal-control
// problem it condenses, with the state s_k = [ṗ_k; p_k; u_{k−1}; σ] (NX = 3m + 1) and the input
// w_k = Δu_k (NU = m); f_ext is constant over the prediction and enters as a known offset:
//
//   min  Σ_{k<H} ½ e_kᵀ R e_k + ½ w₂ σ² + w₁ σ
//   s.t. s_{k+1} = A s_k + B w_k + b(f)            (eq. 12–13 with u_k = u_{k−1} + Δu_k)
//        e_k = [K_ṗ K_p I 0] s_k + w_k + d_k,  d_k = K_f f − K x^r_k − u^r_k   (eq. 15)
//        dⱼᵀ ṗ_{step} − s₁ σ ≤ vⱼ                    (the soft speed-polytope rows, eq. 25 + §8.3)
//        Δu_min ≤ w_k ≤ Δu_max,  σ ≥ 0              (the Δu box, eq. 25)
//
// with ṗ_{step} of a look-ahead row (step > H) the rollout of s_H with u_{H−1} held (§8.2).
// Each iteration is one Riccati recursion over the H stages, O(H (NX + NU)³), the cost per
// iteration of HPIPM's method; Mehrotra's predictor-corrector takes two solves per factorization.
// Everything is sized at setup(); solve() allocates nothing.
#pragma once

#include <mpic/mpic.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace probe {

struct StageIpmSettings {
  int max_iterations = 60;
  // relative to s_p = 1 + max |bound| and s_d = 1 + max |linear cost term| of the step's QP
  double tol_primal = 1e-10;  ///< rows' residual / s_p
  double tol_dual = 1e-9;     ///< stationarity residual / s_d
  double tol_gap = 1e-12;     ///< mean complementarity tᵀλ / rows, / s_d
  double step_fraction = 0.995;
  std::FILE* trace = nullptr;  ///< one line per iteration when set
};

struct StageIpmInfo {
  int iterations = 0;
  bool converged = false;
  double primal_residual = 0, dual_residual = 0, gap = 0;
};

template <int M>
class StageIpm {
 public:
  static constexpr int NX = 3 * M + 1;  // s = [ṗ; p; u_prev; σ]
  static constexpr int NU = M;          // w = Δu
  static constexpr int NZ = NX + NU;
  using MatXX = Eigen::Matrix<double, NX, NX>;
  using MatUX = Eigen::Matrix<double, NU, NX>;
  using MatUU = Eigen::Matrix<double, NU, NU>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatZZ = Eigen::Matrix<double, NZ, NZ>;
  using VecX = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using VecZ = Eigen::Matrix<double, NZ, 1>;
  using RowsZ = Eigen::Matrix<double, Eigen::Dynamic, NZ>;

  /// From the library's problem: its model, K, R, soft weights, Δu box and direction rows.
  /// Throws std::invalid_argument for a problem this probe does not cover (other row kinds,
  /// another m, more than one slack).
  void setup(const mpic::CondensedProblem& pb, const StageIpmSettings& settings = {}) {
    if (pb.m() != M) throw std::invalid_argument("StageIpm: problem m = " + std::to_string(pb.m()));
    if (pb.n_slack() > 1) throw std::invalid_argument("StageIpm: more than one slack");
    set_ = settings;
    H_ = pb.horizon();
    const double dt = pb.model().dt;
    const Eigen::MatrixXd& Ad = pb.model().A;  // 3m × 3m, x = [ṗ; p; f]
    const Eigen::MatrixXd& Bd = pb.model().B;  // 3m × m
    A_.setZero();
    B_.setZero();
    A_.template topLeftCorner<2 * M, 2 * M>() = Ad.topLeftCorner(2 * M, 2 * M);
    A_.template block<2 * M, M>(0, 2 * M) = Bd.topRows(2 * M);
    A_.template block<M, M>(2 * M, 2 * M).setIdentity();
    A_(NX - 1, NX - 1) = 1.0;
    B_.template topRows<2 * M>() = Bd.topRows(2 * M);
    B_.template block<M, M>(2 * M, 0).setIdentity();
    Af_ = Ad.block(0, 2 * M, 2 * M, M);  // the force columns of the model (zero for p̈ = u)
    Kf_ = pb.K().rightCols(M);
    Kx_ = pb.K();
    // stage cost ½ eᵀRe, e = C s + w + d (eq. 15)
    Eigen::Matrix<double, M, NZ> CD = Eigen::Matrix<double, M, NZ>::Zero();
    CD.template leftCols<2 * M>() = pb.K().leftCols(2 * M);
    CD.template block<M, M>(0, 2 * M).setIdentity();
    CD.template block<M, M>(0, NX).setIdentity();
    CD_ = CD;
    R_ = pb.R();
    Hc_ = CD.transpose() * R_ * CD;
    const int nd = pb.n_du();
    has_slack_ = pb.n_slack() == 1;
    w2_ = has_slack_ ? pb.P()(nd, nd) : 1.0;
    w1_ = has_slack_ ? -pb.unconstrained_slack() * w2_ : 0.0;
    const mpic::Limits& lim = pb.limits();
    dumin_ = lim.delta_u_min;
    dumax_ = lim.delta_u_max;
    // the direction rows, one list per stage 0..H (stage H: look-ahead rows on s_H)
    std::vector<std::vector<int>> at(H_ + 1);
    const auto& rows = pb.rows();
    for (int r = 0; r < static_cast<int>(rows.size()); ++r) {
      if (rows[r].kind != mpic::RowKind::kVelocityDirection)
        throw std::invalid_argument("StageIpm: row " + std::to_string(r) + " is not a speed-direction row");
      at[rows[r].step <= H_ ? rows[r].step - 1 : H_].push_back(r);  // ṗ_step from stage step − 1, or s_H
    }
    G_.assign(H_ + 1, RowsZ());
    hb_.assign(H_ + 1, Eigen::VectorXd());
    hf_.assign(H_ + 1, Eigen::MatrixXd());
    for (int k = 0; k <= H_; ++k) {
      const int nr = static_cast<int>(at[k].size());
      G_[k].setZero(nr, NZ);
      hb_[k].resize(nr);
      hf_[k].setZero(nr, M);
      for (int i = 0; i < nr; ++i) {
        const mpic::ConstraintRow& row = rows[at[k][i]];
        const Eigen::RowVectorXd d = lim.velocity_directions.row(row.axis);
        if (row.step <= H_) {  // ṗ_{k+1} = A_v [ṗ; p]_k + B_v (u_{k−1} + w_k) + A_f,v f
          G_[k].row(i).template head<2 * M>() = d * Ad.topLeftCorner(M, 2 * M);
          G_[k].row(i).template segment<M>(2 * M) = d * Bd.topRows(M);
          G_[k].row(i).template segment<M>(NX) = d * Bd.topRows(M);
          hf_[k].row(i) = d * Ad.block(0, 2 * M, M, M);
        } else {  // look-ahead: x_{H+l} from x_H with u_{H−1} held, l = step − H
          Eigen::MatrixXd Phi = Eigen::MatrixXd::Identity(3 * M, 3 * M), Psi = Eigen::MatrixXd::Zero(3 * M, M);
          for (int l = 0; l < row.step - H_; ++l) {
            Psi = Ad * Psi + Bd;
            Phi = Ad * Phi;
          }
          G_[k].row(i).template head<2 * M>() = d * Phi.topLeftCorner(M, 2 * M);
          G_[k].row(i).template segment<M>(2 * M) = d * Psi.topRows(M);
          hf_[k].row(i) = d * Phi.block(0, 2 * M, M, M);
        }
        // the physical slack coefficient (the QP row is scale × the physical row)
        G_[k](i, NX - 1) = row.slack >= 0 ? row.slack_coef / row.scale : 0.0;
        hb_[k][i] = lim.velocity_direction_max[row.axis];
      }
    }
    // workspace
    z_.assign(H_ + 1, VecZ::Zero());
    dz_ = z_;
    grad_ = z_;
    g_.assign(H_ + 1, VecZ::Zero());
    h_ = hb_;
    auto sized = [&](std::vector<Eigen::VectorXd>& v) {
      v.resize(H_ + 1);
      for (int k = 0; k <= H_; ++k) v[k].setZero(G_[k].rows());
    };
    for (auto* v : {&t_, &lam_, &rp_, &rc_, &dt_, &dl_, &dta_, &dla_, &tmp_}) sized(*v);
    auto boxed = [&](std::vector<VecU>& v) { v.assign(H_, VecU::Zero()); };
    for (auto* v : {&tl_, &tu_, &ll_, &lu_, &rpl_, &rpu_, &rcl_, &rcu_, &dtl_, &dtu_, &dll_, &dlu_, &dtla_, &dtua_,
                    &dlla_, &dlua_})
      boxed(*v);
    Kg_.assign(H_, MatUX::Zero());
    kff_.assign(H_, VecU::Zero());
    St_.assign(H_, MatUX::Zero());
    Rt_.assign(H_, Eigen::LLT<MatUU>(NU));
    n_ineq_ = 2 * NU * H_ + (has_slack_ ? 1 : 0);
    for (int k = 0; k <= H_; ++k) n_ineq_ += static_cast<int>(G_[k].rows());
  }

  StageIpmSettings& settings() { return set_; }
  double slack() const { return z_[0][NX - 1]; }  ///< σ of the last solve

  /// Solves the QP of (x0, u_prev, x_ref, u_ref) as CondensedProblem builds it; du receives
  /// the plan Δu_0..Δu_{H−1} (mH). Cold start. No allocation.
  StageIpmInfo solve(const Eigen::VectorXd& x0, const Eigen::VectorXd& u_prev, const mpic::RowMatrixXd& x_ref,
                     const mpic::RowMatrixXd& u_ref, Eigen::VectorXd& du) {
    const VecU f = x0.tail<M>();
    // offsets of this step: dynamics b(f), stage residual d_k, the rows' bounds
    bf_.setZero();
    bf_.template head<2 * M>() = Af_ * f;
    for (int k = 0; k < H_; ++k) {
      const VecU d = Kf_ * f - Kx_ * x_ref.row(k).transpose() - u_ref.row(k).transpose();
      g_[k] = CD_.transpose() * (R_ * d);
    }
    if (has_slack_) g_[0][NX - 1] += w1_;
    double sp = 1.0, sd = 1.0;
    for (int k = 0; k <= H_; ++k) {
      h_[k] = hb_[k];
      h_[k].noalias() -= hf_[k] * f;
      if (h_[k].size()) sp = std::max(sp, 1.0 + h_[k].cwiseAbs().maxCoeff());
      sd = std::max(sd, 1.0 + g_[k].cwiseAbs().maxCoeff());
    }
    sp = std::max(sp, 1.0 + std::max(dumin_.cwiseAbs().maxCoeff(), dumax_.cwiseAbs().maxCoeff()));
    // initial point: the rollout of w = 0 with σ = 0; slacks and multipliers from the rows
    z_[0].setZero();
    z_[0].template head<2 * M>() = x0.head<2 * M>();
    z_[0].template segment<M>(2 * M) = u_prev;
    for (int k = 0; k < H_; ++k) {
      z_[k].template tail<NU>().setZero();
      z_[k + 1].template head<NX>() = A_ * z_[k].template head<NX>() + bf_;
    }
    for (int k = 0; k <= H_; ++k) t_[k].setZero();
    for (int k = 0; k < H_; ++k) tl_[k].setZero(), tu_[k].setZero();
    ts_ = 0.0;
    primal_residuals();  // rp = Gz − h with t = 0
    for (int k = 0; k <= H_; ++k) {
      t_[k] = (-rp_[k]).cwiseMax(kInit);  // rp = Gz − h with t = 0 here
      lam_[k].setOnes();
    }
    for (int k = 0; k < H_; ++k) {
      tl_[k] = (-rpl_[k]).cwiseMax(kInit);
      tu_[k] = (-rpu_[k]).cwiseMax(kInit);
      ll_[k].setOnes();
      lu_[k].setOnes();
    }
    ts_ = std::max(-rps_, kInit), ls_ = 1.0;
    StageIpmInfo info;
    for (int it = 0; it <= set_.max_iterations; ++it) {
      primal_residuals();
      const double mu = gap();
      const double rd = dual_residual();
      info.iterations = it;
      info.primal_residual = max_primal();
      info.dual_residual = rd;
      info.gap = mu;
      if (set_.trace) std::fprintf(set_.trace, "  it %d primal %.2e dual %.2e gap %.2e (scales %.1e %.1e)\n", it,
                                   info.primal_residual, rd, mu, sp, sd);
      if (info.primal_residual <= set_.tol_primal * sp && rd <= set_.tol_dual * sd && mu <= set_.tol_gap * sd) {
        info.converged = true;
        break;
      }
      if (it == set_.max_iterations) break;
      factorize();
      // predictor (affine scaling): rc = t∘λ
      set_rc(0.0, 0.0, false);
      solve_step();
      const double a_aff = max_step();
      const double mu_aff = gap_after(a_aff);
      const double sigma = std::pow(mu_aff / mu, 3);
      keep_affine();
      // corrector: rc = t∘λ + Δt_aff∘Δλ_aff − σμ
      set_rc(sigma, mu, true);
      solve_step();
      const double a = std::min(1.0, set_.step_fraction * max_step());
      take(a);
    }
    for (int k = 0; k < H_; ++k) du.segment<M>(M * k) = z_[k].template tail<NU>();
    return info;
  }

 private:
  // rp = G z + t − h for every inequality (with the current t)
  void primal_residuals() {
    for (int k = 0; k <= H_; ++k) {
      rp_[k] = t_[k] - h_[k];
      rp_[k].noalias() += G_[k] * z_[k];
    }
    for (int k = 0; k < H_; ++k) {
      const VecU w = z_[k].template tail<NU>();
      rpl_[k] = -w + dumin_ + tl_[k];  // −w ≤ −Δu_min
      rpu_[k] = w - dumax_ + tu_[k];   //  w ≤ Δu_max
    }
    rps_ = -z_[0][NX - 1] + ts_;  // −σ ≤ 0
  }
  double max_primal() const {
    double r = has_slack_ ? std::abs(rps_) : 0.0;
    for (int k = 0; k <= H_; ++k)
      if (rp_[k].size()) r = std::max(r, rp_[k].cwiseAbs().maxCoeff());
    for (int k = 0; k < H_; ++k) r = std::max({r, rpl_[k].cwiseAbs().maxCoeff(), rpu_[k].cwiseAbs().maxCoeff()});
    return r;
  }
  double gap() const {
    double s = has_slack_ ? ts_ * ls_ : 0.0;
    for (int k = 0; k <= H_; ++k) s += t_[k].dot(lam_[k]);
    for (int k = 0; k < H_; ++k) s += tl_[k].dot(ll_[k]) + tu_[k].dot(lu_[k]);
    return s / n_ineq_;
  }
  // ∇f + Gᵀλ per stage into grad_, then the stationarity residual with the costates ν of the
  // dynamics, ν_k = ∇_s L_k + Aᵀ ν_{k+1}: the largest |∇_w L_k + Bᵀ ν_{k+1}| and |ν_0,σ|
  double dual_residual() {
    for (int k = 0; k <= H_; ++k) {
      grad_[k].setZero();
      if (k < H_) grad_[k].noalias() = Hc_ * z_[k] + g_[k];
      grad_[k].noalias() += G_[k].transpose() * lam_[k];
      if (k < H_) grad_[k].template tail<NU>() += lu_[k] - ll_[k];
    }
    if (has_slack_) {
      grad_[0][NX - 1] += w2_ * z_[0][NX - 1] - ls_;
    }
    VecX nu = grad_[H_].template head<NX>();
    double r = 0.0;
    for (int k = H_ - 1; k >= 0; --k) {
      const VecU rw = grad_[k].template tail<NU>() + B_.transpose() * nu;
      r = std::max(r, rw.cwiseAbs().maxCoeff());
      nu = grad_[k].template head<NX>() + A_.transpose() * nu;
    }
    if (has_slack_) r = std::max(r, std::abs(nu[NX - 1]));
    return r;
  }
  // the Riccati factorization of the Newton system's Hessian, H_c + Gᵀ (Λ/T) G per stage
  void factorize() {
    MatZZ Hk;
    Hk.setZero();
    add_rows(H_, Hk);
    MatXX P = Hk.template topLeftCorner<NX, NX>();
    for (int k = H_ - 1; k >= 0; --k) {
      Hk = Hc_;
      add_rows(k, Hk);
      Hk.diagonal().template tail<NU>() += ll_[k].cwiseQuotient(tl_[k]) + lu_[k].cwiseQuotient(tu_[k]);
      if (k == 0 && has_slack_) Hk(NX - 1, NX - 1) += w2_ + ls_ / ts_;
      const MatXX PA = P * A_;
      const MatXU PB = P * B_;
      MatUU Rt = Hk.template bottomRightCorner<NU, NU>();
      Rt.noalias() += B_.transpose() * PB;
      St_[k] = Hk.template bottomLeftCorner<NU, NX>();
      St_[k].noalias() += B_.transpose() * PA;
      MatXX Pn = Hk.template topLeftCorner<NX, NX>();
      Pn.noalias() += A_.transpose() * PA;
      Rt_[k].compute(Rt);
      Kg_[k] = -Rt_[k].solve(St_[k]);
      Pn.noalias() += St_[k].transpose() * Kg_[k];
      P = 0.5 * (Pn + Pn.transpose());
    }
    P0ss_ = P(NX - 1, NX - 1);
  }
  // Hk += Gᵀ (Λ/T) G over the rows of stage k, one rank-one update per row
  void add_rows(int k, MatZZ& Hk) const {
    for (int i = 0; i < G_[k].rows(); ++i) {
      const VecZ g = G_[k].row(i).transpose();
      Hk.noalias() += (lam_[k][i] / t_[k][i]) * (g * g.transpose());
    }
  }
  // rc of the predictor (corrector = false) or of the corrector
  void set_rc(double sigma, double mu, bool corrector) {
    const double c = sigma * mu;
    for (int k = 0; k <= H_; ++k) {
      rc_[k] = t_[k].cwiseProduct(lam_[k]);
      if (corrector) rc_[k].array() += dta_[k].cwiseProduct(dla_[k]).array() - c;
    }
    for (int k = 0; k < H_; ++k) {
      rcl_[k] = tl_[k].cwiseProduct(ll_[k]);
      rcu_[k] = tu_[k].cwiseProduct(lu_[k]);
      if (corrector) {
        rcl_[k].array() += dtla_[k].cwiseProduct(dlla_[k]).array() - c;
        rcu_[k].array() += dtua_[k].cwiseProduct(dlua_[k]).array() - c;
      }
    }
    rcs_ = ts_ * ls_ + (corrector ? dtsa_ * dlsa_ - c : 0.0);
  }
  // the Newton step for the current rc: the Riccati solve of the gradient
  // ∇f + Gᵀ[λ + (λ∘rp − rc)/t], then Δt = −rp − GΔz and Δλ = (−rc − λ∘Δt)/t
  void solve_step() {
    // gradient (reuses grad_ = ∇f + Gᵀλ + box terms from dual_residual())
    VecZ gk = grad_[H_];
    tmp_[H_] = (lam_[H_].cwiseProduct(rp_[H_]) - rc_[H_]).cwiseQuotient(t_[H_]);
    gk.noalias() += G_[H_].transpose() * tmp_[H_];
    VecX p = gk.template head<NX>();
    for (int k = H_ - 1; k >= 0; --k) {
      gk = grad_[k];
      tmp_[k] = (lam_[k].cwiseProduct(rp_[k]) - rc_[k]).cwiseQuotient(t_[k]);
      gk.noalias() += G_[k].transpose() * tmp_[k];
      gk.template tail<NU>() += -(ll_[k].cwiseProduct(rpl_[k]) - rcl_[k]).cwiseQuotient(tl_[k]) +
                                (lu_[k].cwiseProduct(rpu_[k]) - rcu_[k]).cwiseQuotient(tu_[k]);
      if (k == 0 && has_slack_) gk[NX - 1] += -(ls_ * rps_ - rcs_) / ts_;
      VecU rt = gk.template tail<NU>();
      rt.noalias() += B_.transpose() * p;
      kff_[k] = -Rt_[k].solve(rt);
      VecX pn = gk.template head<NX>();
      pn.noalias() += A_.transpose() * p;
      pn.noalias() += St_[k].transpose() * kff_[k];
      p = pn;
    }
    VecX ds = VecX::Zero();
    if (has_slack_) ds[NX - 1] = -p[NX - 1] / P0ss_;
    for (int k = 0; k < H_; ++k) {
      const VecU dw = Kg_[k] * ds + kff_[k];
      dz_[k].template head<NX>() = ds;
      dz_[k].template tail<NU>() = dw;
      ds = A_ * ds + B_ * dw;
    }
    dz_[H_].template head<NX>() = ds;
    dz_[H_].template tail<NU>().setZero();
    for (int k = 0; k <= H_; ++k) {
      dt_[k] = -rp_[k];
      dt_[k].noalias() -= G_[k] * dz_[k];
      dl_[k] = (-rc_[k] - lam_[k].cwiseProduct(dt_[k])).cwiseQuotient(t_[k]);
    }
    for (int k = 0; k < H_; ++k) {
      const VecU dw = dz_[k].template tail<NU>();
      dtl_[k] = -rpl_[k] + dw;
      dtu_[k] = -rpu_[k] - dw;
      dll_[k] = (-rcl_[k] - ll_[k].cwiseProduct(dtl_[k])).cwiseQuotient(tl_[k]);
      dlu_[k] = (-rcu_[k] - lu_[k].cwiseProduct(dtu_[k])).cwiseQuotient(tu_[k]);
    }
    dts_ = -rps_ + dz_[0][NX - 1];
    dls_ = (-rcs_ - ls_ * dts_) / ts_;
  }
  static double ratio(const Eigen::VectorXd& v, const Eigen::VectorXd& dv, double a) {
    for (int i = 0; i < v.size(); ++i)
      if (dv[i] < 0) a = std::min(a, -v[i] / dv[i]);
    return a;
  }
  static double ratio(const VecU& v, const VecU& dv, double a) {
    for (int i = 0; i < NU; ++i)
      if (dv[i] < 0) a = std::min(a, -v[i] / dv[i]);
    return a;
  }
  double max_step() const {
    double a = 1.0 / set_.step_fraction;  // so that a full step stays possible after the fraction
    for (int k = 0; k <= H_; ++k) a = ratio(lam_[k], dl_[k], ratio(t_[k], dt_[k], a));
    for (int k = 0; k < H_; ++k)
      a = ratio(ll_[k], dll_[k], ratio(lu_[k], dlu_[k], ratio(tl_[k], dtl_[k], ratio(tu_[k], dtu_[k], a))));
    if (has_slack_) {
      if (dts_ < 0) a = std::min(a, -ts_ / dts_);
      if (dls_ < 0) a = std::min(a, -ls_ / dls_);
    }
    return std::min(a, 1.0);
  }
  double gap_after(double a) const {
    double s = has_slack_ ? (ts_ + a * dts_) * (ls_ + a * dls_) : 0.0;
    for (int k = 0; k <= H_; ++k) s += (t_[k] + a * dt_[k]).dot(lam_[k] + a * dl_[k]);
    for (int k = 0; k < H_; ++k)
      s += (tl_[k] + a * dtl_[k]).dot(ll_[k] + a * dll_[k]) + (tu_[k] + a * dtu_[k]).dot(lu_[k] + a * dlu_[k]);
    return s / n_ineq_;
  }
  void keep_affine() {
    for (int k = 0; k <= H_; ++k) dta_[k] = dt_[k], dla_[k] = dl_[k];
    for (int k = 0; k < H_; ++k) dtla_[k] = dtl_[k], dtua_[k] = dtu_[k], dlla_[k] = dll_[k], dlua_[k] = dlu_[k];
    dtsa_ = dts_, dlsa_ = dls_;
  }
  void take(double a) {
    for (int k = 0; k <= H_; ++k) {
      z_[k] += a * dz_[k];
      t_[k] += a * dt_[k];
      lam_[k] += a * dl_[k];
    }
    for (int k = 0; k < H_; ++k) {
      tl_[k] += a * dtl_[k], tu_[k] += a * dtu_[k], ll_[k] += a * dll_[k], lu_[k] += a * dlu_[k];
    }
    ts_ += a * dts_, ls_ += a * dls_;
  }

  StageIpmSettings set_;
  int H_ = 0, n_ineq_ = 0;
  bool has_slack_ = false;
  double w1_ = 0, w2_ = 1, P0ss_ = 1;
  MatXX A_;
  MatXU B_;
  Eigen::Matrix<double, 2 * M, M> Af_;
  Eigen::Matrix<double, M, M> Kf_, R_;
  Eigen::Matrix<double, M, 3 * M> Kx_;
  Eigen::Matrix<double, M, NZ> CD_;
  MatZZ Hc_;
  VecU dumin_, dumax_;
  VecX bf_;
  std::vector<RowsZ> G_;
  std::vector<Eigen::VectorXd> hb_, h_;
  std::vector<Eigen::MatrixXd> hf_;
  std::vector<VecZ> z_, dz_, grad_, g_;
  std::vector<Eigen::VectorXd> t_, lam_, rp_, rc_, dt_, dl_, dta_, dla_, tmp_;
  static constexpr double kInit = 1.0;  // least initial slack of a row
  std::vector<VecU> tl_, tu_, ll_, lu_, rpl_, rpu_, rcl_, rcu_, dtl_, dtu_, dll_, dlu_, dtla_, dtua_, dlla_, dlua_;
  double ts_ = 1, ls_ = 1, rps_ = 0, rcs_ = 0, dts_ = 0, dls_ = 0, dtsa_ = 0, dlsa_ = 0;
  std::vector<MatUX> Kg_, St_;
  std::vector<VecU> kff_;
  std::vector<Eigen::LLT<MatUU>> Rt_;
};

}  // namespace probe
