#include "mpic/detail/row_structure.hpp"

#include <utility>

namespace mpic {

RowStructure::RowStructure(int m, int horizon, int lookahead, double dt, int n_du, std::vector<ConstraintRow> rows,
                           Eigen::MatrixXd directions)
    : m_(m), H_(horizon), Hc_(horizon + lookahead), nu_(n_du), dt_(dt), rows_(std::move(rows)),
      D_(std::move(directions)) {}

RowStructure::Workspace RowStructure::make_workspace() const {
  Workspace ws;
  ws.w.setZero(Hc_, m_);
  ws.v.setZero(Hc_ + 1, m_);
  ws.p.setZero(Hc_ + 1, m_);
  return ws;
}

void RowStructure::apply(const Eigen::VectorXd& z, Eigen::VectorXd& gz, bool with_slack) const {
  Workspace ws = make_workspace();
  apply(z, gz, ws, with_slack);
}

RowStructure RowStructure::held_hard(std::vector<int>& lower, std::vector<int>& upper) const {
  std::vector<ConstraintRow> hard;
  lower.clear();
  upper.clear();
  const int nr = rows();
  for (int r = 0; r < nr; ++r) {
    ConstraintRow row = rows_[r];
    int lo = row.side >= 0 ? r : -1, hi = row.side <= 0 ? r : -1;
    if (row.side > 0 && r + 1 < nr) {
      const ConstraintRow& next = rows_[r + 1];
      if (next.side < 0 && next.slack == row.slack && next.kind == row.kind && next.axis == row.axis &&
          next.step == row.step)
        hi = ++r;  // the upper side of the same bound
    }
    row.slack = -1;
    row.side = 0;
    row.slack_coef = 0.0;
    hard.push_back(row);
    lower.push_back(lo);
    upper.push_back(hi);
  }
  return RowStructure(m_, H_, Hc_ - H_, dt_, nu_, std::move(hard), D_);
}

void RowStructure::apply(const Eigen::VectorXd& z, Eigen::VectorXd& gz, Workspace& ws, bool with_slack) const {
  Eigen::MatrixXd &w_ = ws.w, &v_ = ws.v, &p_ = ws.p;
  const int m = m_;
  const double h2 = 0.5 * dt_ * dt_;
  // w_k = u_k − u_{−1} = Σ_{j≤k} Δu_j (eq. 20's 𝓣), held after the horizon
  for (int i = 0; i < m; ++i) {
    double acc = 0.0;
    for (int k = 0; k < Hc_; ++k) {
      if (k < H_) acc += z[k * m + i];
      w_(k, i) = acc;
    }
  }
  // eq. 13 with the exact ZOH of the double integrator, from v_0 = p_0 = 0 (free response apart)
  for (int k = 0; k < Hc_; ++k)
    for (int i = 0; i < m; ++i) {
      v_(k + 1, i) = v_(k, i) + dt_ * w_(k, i);
      p_(k + 1, i) = p_(k, i) + dt_ * v_(k, i) + h2 * w_(k, i);
    }
  const int nr = rows();
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& R = rows_[r];
    double val = 0.0;
    switch (R.kind) {
      case RowKind::kVelocity: val = v_(R.step, R.axis); break;
      case RowKind::kPosition: val = p_(R.step, R.axis); break;
      case RowKind::kAcceleration: val = w_(R.step, R.axis); break;
      case RowKind::kVelocityDirection: val = D_.row(R.axis).dot(v_.row(R.step)); break;
    }
    gz[r] = R.scale * val + (with_slack && R.slack >= 0 ? R.slack_coef * z[nu_ + R.slack] : 0.0);
  }
}

}  // namespace mpic
