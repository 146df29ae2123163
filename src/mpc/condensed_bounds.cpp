// mpic: the condensed problem's bounds per tick (paper eq. 25): the Δu box and the rows'
// bounds at the current x0, u_{−1} (bounds(), held_bounds()), the violation of a plan, and the
// online change of the limits' values (set_limit_values) with the same rows.
#include "mpic/mpc/condensed.hpp"

#include <algorithm>
#include <cmath>

#include "condensed_caches.hpp"
#include "mpc/rows/row_family.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// The bounds of nr rows at xu = [x0; u_{−1}]: the free response off = Ω[x0; u_{−1}] of each
// row (eq. 25) from its nonzeros, then lbA = scale·(lo − off) in the branch-free form
// scale·lo − scale·off (−inf − finite = −inf). No allocation.
void fill_row_bounds(const detail::OffsetCache& of, int m, int nr, const double* xu, const double* lo_s,
                     const double* hi_s, const double* sc, double* l, double* h) {
  if (m == 1) {
    const double* o = of.off_one.data();
    const double a0 = xu[0], a1 = xu[1], a2 = xu[2], a3 = xu[3];
    for (int r = 0; r < nr; ++r) {
      const double off = o[r] * a0 + o[nr + r] * a1 + o[2 * nr + r] * a2 + o[3 * nr + r] * a3;
      l[r] = lo_s[r] - off;
      h[r] = hi_s[r] - off;
    }
    return;
  }
  if (of.off3) {
    // every row has ≤ 3 nonzeros (no direction rows): fixed width
    for (int r = 0; r < nr; ++r) {
      const int* ix = &of.off3_idx[3 * r];
      const double* v = &of.off3_val[3 * r];
      const double off = v[0] * xu[ix[0]] + v[1] * xu[ix[1]] + v[2] * xu[ix[2]];
      l[r] = lo_s[r] - sc[r] * off;
      h[r] = hi_s[r] - sc[r] * off;
    }
    return;
  }
  for (int r = 0; r < nr; ++r) {
    double off = 0.0;
    for (int e = of.off_ptr[r]; e < of.off_ptr[r + 1]; ++e) off += of.off_val[e] * xu[of.off_idx[e]];
    l[r] = lo_s[r] - sc[r] * off;
    h[r] = hi_s[r] - sc[r] * off;
  }
}

}  // namespace

void CondensedProblem::build_row_bounds() noexcept {
  const int nr = n_rows();
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = rows_[r];
    // the physical bounds of the row, by its family (rows/)
    detail::kRowFamilies[cache_->row_family[r]]->values(lim_, cr.axis, row_lo_[r], row_hi_[r]);
    // scaled QP bounds of the rows, −inf / +inf where a side is absent (soft rows carry one side)
    row_sc_[r] = cr.scale;
    row_lo_s_[r] = (cr.side >= 0 && std::isfinite(row_lo_[r])) ? cr.scale * row_lo_[r] : -kInf;
    row_hi_s_[r] = (cr.side <= 0 && std::isfinite(row_hi_[r])) ? cr.scale * row_hi_[r] : kInf;
  }
  build_held_bounds();
}

bool CondensedProblem::same_rows(const Limits& lim, int axis) const noexcept {
  if (axis >= 0 && (m_ != 1 || axis >= lim.dim())) return false;
  if (axis < 0 && lim.dim() != m_) return false;
  for (int f = 0; f < detail::kRowFamilyCount; ++f)  // (no reason asked: nothing allocates)
    if (!detail::kRowFamilies[f]->same(lim_, lim, axis, nullptr)) return false;
  return true;
}

bool CondensedProblem::set_limit_values(const Limits& lim, int axis) noexcept {
  if (!same_rows(lim, axis)) return false;
  for (int f = 0; f < detail::kRowFamilyCount; ++f) detail::kRowFamilies[f]->take(lim_, lim, axis);
  if (axis < 0 && lim.force_max.size() == lim_.force_max.size()) lim_.force_max = lim.force_max;
  build_row_bounds();
  return true;
}

void CondensedProblem::box_and_point(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                     CondensedWorkspace& ws) const {
  // the Δu box of every stage, and [x0; u_{−1}] contiguous in roll_x (4m entries)
  for (int k = 0; k < H_; ++k)
    for (int i = 0; i < m_; ++i) {
      lb[k * m_ + i] = lim_.delta_u_min[i];
      ub[k * m_ + i] = lim_.delta_u_max[i];
    }
  const int n = 3 * m_;
  double* xu = ws.roll_x.data();
  for (int j = 0; j < n; ++j) xu[j] = x0[j];
  for (int i = 0; i < m_; ++i) xu[n + i] = u_prev[i];
}

void CondensedProblem::bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb,
                              VectorXd& ub, VectorXd& lbA, VectorXd& ubA, CondensedWorkspace& ws) const {
  box_and_point(x0, u_prev, lb, ub, ws);
  const int nu = n_du();
  for (int j = 0; j < ns_; ++j) {
    lb[nu + j] = 0.0;
    ub[nu + j] = kInf;
  }
  fill_row_bounds(cache_->offsets, m_, n_rows(), ws.roll_x.data(), row_lo_s_.data(), row_hi_s_.data(),
                  row_sc_.data(), lbA.data(), ubA.data());
}

bool CondensedProblem::held_bounds(const VectorXd& x0, const VectorXd& u_prev, VectorXd& lb, VectorXd& ub,
                                   VectorXd& lbA, VectorXd& ubA, CondensedWorkspace& ws) const {
  const detail::HeldRows& h = cache_->held;
  const auto nh = static_cast<Eigen::Index>(h.lo_s.size());
  if (!h.ok || lb.size() != n_du() || ub.size() != n_du() || lbA.size() != nh || ubA.size() != nh) return false;
  box_and_point(x0, u_prev, lb, ub, ws);
  fill_row_bounds(h.offsets, m_, static_cast<int>(nh), ws.roll_x.data(), h.lo_s.data(), h.hi_s.data(),
                  h.sc.data(), lbA.data(), ubA.data());
  return true;
}

double CondensedProblem::max_violation(const VectorXd& x0, const VectorXd& u_prev,
                                       const VectorXd& z, bool soft_only, CondensedWorkspace& ws) const {
  // all rows at once (the Δu part of G z by the trajectory recursion), then the offsets
  structure_.apply(z, ws.row_work, ws.rows, false);
  double worst = 0.0;
  for (int r = 0; r < n_rows(); ++r) {
    const ConstraintRow& cr = rows_[r];
    if (soft_only && cr.slack < 0) continue;
    double v = ws.row_work[r] / cr.scale + row_x0_.row(r).dot(x0) + row_u_.row(r).dot(u_prev);
    worst = std::max(worst, std::max(row_lo_[r] - v, v - row_hi_[r]));
  }
  return worst;
}

}  // namespace mpic
