// mpic: the rollouts of the condensed problem, per tick and without allocation: the
// unconstrained point (eq. 24 as the impedance law on eq. 13) and the prediction of a plan
// (eq. 13); the workspace and the allocating forms.
#include "mpic/mpc/condensed.hpp"

#include "condensed_caches.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

void CondensedProblem::unconstrained_point(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                           const RowMatrixXd& u_ref, VectorXd& z, CondensedWorkspace& ws) const {
  // Δu = −Γ⁻¹c(θ): stage by stage, u_k = u^r_k + K(x^r_k − x_k) (eq. 14) with x_k predicted by the
  // ZOH double integrator of eq. 13 (as in predict()), and Δu_k = u_k − u_{k−1} (eq. 16).
  const int m = m_, n = 3 * m;
  const double dt = model_.dt, h2 = 0.5 * dt * dt;
  if (m == 1) {
    // One axis (the split path): with c_k = u^r_k + K x^r_k − k_f f, u_k = c_k − k_v v_k − k_p p_k and
    // the closed loop (v, p)_{k+1} = A_cl (v, p)_k + b c_k; only this 2-state recursion is
    // sequential, and it advances two stages per step, (v, p)_{k+2} = A_cl² (v, p)_k +
    // A_cl b c_k + b c_{k+1} (A_cl², A_cl b from setup), which halves its dependency chain.
    const double kv = K_(0, 0), kp = K_(0, 1), kf = K_(0, 2), f = x0[2];
    const detail::RolloutCache& rc = cache_->rollout;
    const double a11 = rc.acl[0], a12 = rc.acl[1], a21 = rc.acl[2], a22 = rc.acl[3];
    const double b11 = rc.b11, b12 = rc.b12, b21 = rc.b21, b22 = rc.b22, e1 = rc.e1, e2 = rc.e2;
    double* du = z.data();
    for (int k = 0; k < H_; ++k)  // c_k, kept in du for now
      du[k] = u_ref(k, 0) + kv * x_ref(k, 0) + kp * x_ref(k, 1) + kf * (x_ref(k, 2) - f);
    double v = x0[0], p = x0[1], u_last = u_prev[0];
    int k = 0;
    for (; k + 1 < H_; k += 2) {
      const double c0 = du[k], c1 = du[k + 1];
      const double u0 = c0 - kv * v - kp * p;
      // stage k+1 from stage k (one step) for u_{k+1}; stage k+2 from stage k (two steps)
      const double v1 = (a11 * v + a12 * p) + dt * c0, p1 = (a21 * v + a22 * p) + h2 * c0;
      const double u1 = c1 - kv * v1 - kp * p1;
      const double v2 = (b11 * v + b12 * p) + (e1 * c0 + dt * c1);  // the input terms off the chain
      const double p2 = (b21 * v + b22 * p) + (e2 * c0 + h2 * c1);
      du[k] = u0 - u_last;
      du[k + 1] = u1 - u0;
      u_last = u1;
      v = v2;
      p = p2;
    }
    if (k < H_) {
      const double u0 = du[k] - kv * v - kp * p;
      du[k] = u0 - u_last;
    }
  } else if (cache_->rollout.k_diag) {
    // diagonal gain (per-axis impedance): the axes' recursions side by side, so that the
    // independent chains overlap (and the inner loop runs over contiguous per-axis arrays)
    double* v = ws.roll_x.data();
    double* p = v + m;
    double* ul = ws.roll_u.data();
    const double* kv = cache_->rollout.kdiag.data();
    const double* kp = kv + m;
    const double* kf = kv + 2 * m;
    const double* f = x0.data() + 2 * m;
    for (int i = 0; i < m; ++i) {
      v[i] = x0[i];
      p[i] = x0[m + i];
      ul[i] = u_prev[i];
    }
    for (int k = 0; k < H_; ++k) {
      const double* xr = x_ref.data() + static_cast<std::ptrdiff_t>(k) * n;
      const double* ur = u_ref.data() + static_cast<std::ptrdiff_t>(k) * m;
      double* zk = z.data() + static_cast<std::ptrdiff_t>(k) * m;
      for (int i = 0; i < m; ++i) {
        const double u = ur[i] + kv[i] * (xr[i] - v[i]) + kp[i] * (xr[m + i] - p[i]) + kf[i] * (xr[2 * m + i] - f[i]);
        zk[i] = u - ul[i];
        ul[i] = u;
        p[i] += dt * v[i] + h2 * u;
        v[i] += dt * u;
      }
    }
  } else {
    Eigen::VectorXd& rx = ws.roll_x;
    Eigen::VectorXd& ru = ws.roll_u;
    for (int j = 0; j < n; ++j) rx[j] = x0[j];
    for (int i = 0; i < m; ++i) ru[i] = u_prev[i];
    for (int k = 0; k < H_; ++k) {
      for (int i = 0; i < m; ++i) {
        double u = u_ref(k, i);
        for (int j = 0; j < n; ++j) u += K_(i, j) * (x_ref(k, j) - rx[j]);
        z[k * m + i] = u - ru[i];
        ru[i] = u;
      }
      for (int i = 0; i < m; ++i) {
        rx[m + i] += dt * rx[i] + h2 * ru[i];
        rx[i] += dt * ru[i];
      }
    }
  }
  for (int j = 0; j < ns_; ++j) z[n_du() + j] = unconstrained_slack();
}

void CondensedProblem::predict(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& du,
                               RowMatrixXd& x_pred) const {
  // Rollout of eq. 13 with the exact ZOH of the double integrator (A = I + A_c dt,
  // B = [dt; dt²/2; 0]): O(H m) instead of the dense O(H² m²) product with Sdu.
  const int m = m_;
  const double dt = model_.dt, h2 = 0.5 * dt * dt;
  for (int i = 0; i < m; ++i) {
    double v = x0[i], p = x0[m + i], u = u_prev[i];
    const double f = x0[2 * m + i];
    for (int k = 0; k < H_; ++k) {
      u += du[k * m + i];
      p += dt * v + h2 * u;
      v += dt * u;
      x_pred(k, i) = v;
      x_pred(k, m + i) = p;
      x_pred(k, 2 * m + i) = f;
    }
  }
}

CondensedWorkspace CondensedProblem::make_workspace() const {
  CondensedWorkspace ws;
  ws.roll_x.setZero(4 * m_);
  ws.roll_u.setZero(m_);
  ws.row_work.setZero(n_rows());
  ws.rows = structure_.make_workspace();
  return ws;
}

// the allocating forms (tests and inspection)
void CondensedProblem::unconstrained_point(const VectorXd& x0, const VectorXd& u_prev, const RowMatrixXd& x_ref,
                                           const RowMatrixXd& u_ref, VectorXd& z) const {
  CondensedWorkspace ws = make_workspace();
  unconstrained_point(x0, u_prev, x_ref, u_ref, z, ws);
}

void CondensedProblem::bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub, VectorXd& lbA,
                              VectorXd& ubA) const {
  CondensedWorkspace ws = make_workspace();
  bounds(x0, u_prev, lb, ub, lbA, ubA, ws);
}

bool CondensedProblem::held_bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                   VectorXd& lbA, VectorXd& ubA) const {
  CondensedWorkspace ws = make_workspace();
  return held_bounds(x0, u_prev, lb, ub, lbA, ubA, ws);
}

double CondensedProblem::max_violation(const VectorXd& x0, const VectorXd& u_prev, const VectorXd& z,
                                       bool soft_only) const {
  CondensedWorkspace ws = make_workspace();
  return max_violation(x0, u_prev, z, soft_only, ws);
}


}  // namespace mpic
