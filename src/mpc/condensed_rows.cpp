// mpic: the rows of the condensed problem (paper eq. 25), built at setup: G from the rows of
// every constraint family (rows/), the physical offsets and bounds, the trajectory-recursion
// form (row_structure.hpp) and the free-response offset caches of bounds() and held_bounds().
#include "mpic/mpc/condensed.hpp"

#include <cmath>

#include "condensed_caches.hpp"
#include "mpc/rows/row_family.hpp"

namespace mpic {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// The constraint rows of eq. 25 (with L look-ahead stages): G, the physical offsets and bounds,
// and the same rows as a trajectory recursion (row_structure.hpp).
void CondensedProblem::build_rows(const Limits& lim, int L) {
  const int m = m_, H = H_, n = 3 * m, nu = m * H;
  const double dt = model_.dt;
  has_du_box_ = lim.has_delta_u();
  // Look-ahead stages H+1..H+L with the last planned input held (Δu_k = 0 for k ≥ H), on which
  // the state bounds are imposed too (every `stride`-th stage): they let a short horizon see
  // that, under a Δu (jerk) box, braking must start early, which keeps the closed loop stable
  // near position bounds instead of hitting them too fast and winding up the slack.
  const detail::ExtendedPrediction e = detail::extend_prediction(model_, Sx_, Su_, Sdu_, T_, m, H, L);
  std::vector<detail::PendingRow> pend;  // every family's rows, in the order of rows/families.cpp
  detail::RowSink sink(lim, e, T_, m, H, dt, ns_, pend);
  for (int f = 0; f < detail::kRowFamilyCount; ++f) {
    sink.family = f;
    detail::kRowFamilies[f]->build(sink);
  }
  const int nr = static_cast<int>(pend.size()), nv = nu + ns_;
  rows_.clear();
  std::vector<int>& family = cache_->row_family;
  family.clear();
  Gc_ = MatrixXd::Zero(nr, nv);
  row_x0_.resize(nr, n);
  row_u_.resize(nr, m);
  row_lo_.resize(nr);
  row_hi_.resize(nr);
  for (int r = 0; r < nr; ++r) {
    const ConstraintRow& cr = pend[r].row;
    rows_.push_back(cr);
    family.push_back(pend[r].family);
    Gc_.row(r).head(nu) = cr.scale * pend[r].a.transpose();
    if (cr.slack >= 0) {
      // Slack σ ≥ 0 in "stage-1 Δu units": the physical relaxation is σ·s₁ with s₁ = ∂y_1/∂Δu_0
      // (dt for velocity, dt²/2 for position). One unit of Δu_0 thus buys at most one unit of σ,
      // so the penalty w₁ bounds how far the optimizer departs from the impedance law to reduce
      // an unavoidable violation (no wind-up), while w₁ above the multiplier keeps it exact.
      const double coef = cr.scale * cr.slack_unit;
      Gc_(r, nu + cr.slack) = cr.side > 0 ? coef : -coef;  // y + σ s₁ ≥ lb,  y − σ s₁ ≤ ub
      rows_.back().slack_coef = Gc_(r, nu + cr.slack);
    }
    row_x0_.row(r) = pend[r].ox.transpose();
    row_u_.row(r) = pend[r].ou.transpose();
    row_lo_[r] = pend[r].lo;
    row_hi_[r] = pend[r].hi;
  }
  row_lo_s_.assign(nr, -kInf);
  row_hi_s_.assign(nr, kInf);
  row_sc_.assign(nr, 0.0);
  build_row_bounds();
  // the same rows, evaluated through the trajectory recursion (see row_structure.hpp)
  structure_ = RowStructure(m, H, L, dt, nu, rows_, lim.velocity_directions);
}

namespace {

// The free-response offsets of the rows src[0..] (row i of the result: row src[i] of row_x0,
// row_u, scaled by sc) in the forms fill_row_bounds() uses (condensed_caches.hpp).
void build_offset_cache(const MatrixXd& row_x0, const MatrixXd& row_u, const std::vector<double>& sc,
                        const std::vector<int>& src, int m, detail::OffsetCache& o) {
  const int n = 3 * m, nr = static_cast<int>(src.size());
  o.off_ptr.assign(1, 0);
  o.off_idx.clear();
  o.off_val.clear();
  for (const int r : src) {
    for (int j = 0; j < n; ++j)
      if (row_x0(r, j) != 0.0) o.off_idx.push_back(j), o.off_val.push_back(row_x0(r, j));
    for (int j = 0; j < m; ++j)
      if (row_u(r, j) != 0.0) o.off_idx.push_back(n + j), o.off_val.push_back(row_u(r, j));
    o.off_ptr.push_back(static_cast<int>(o.off_idx.size()));
  }
  o.off3 = true;
  for (int r = 0; r < nr; ++r) o.off3 = o.off3 && o.off_ptr[r + 1] - o.off_ptr[r] <= 3;
  o.off3_idx.assign(3 * nr, 0);
  o.off3_val.assign(3 * nr, 0.0);
  if (o.off3)
    for (int r = 0; r < nr; ++r)
      for (int e = o.off_ptr[r], j = 0; e < o.off_ptr[r + 1]; ++e, ++j) {
        o.off3_idx[3 * r + j] = o.off_idx[e];
        o.off3_val[3 * r + j] = o.off_val[e];
      }
  // one axis (the split path): the scaled offsets as a dense nr × 4 matrix over [v; p; f; u_{−1}],
  // so that the bounds are four vectorized passes over the rows instead of gathers
  if (m == 1) {
    o.off_one.resize(nr, 4);
    for (int i = 0; i < nr; ++i) {
      const int r = src[i];
      for (int j = 0; j < 3; ++j) o.off_one(i, j) = sc[r] * row_x0(r, j);
      o.off_one(i, 3) = sc[r] * row_u(r, 0);
    }
  }
}

}  // namespace

// The free-response offsets of the rows, and of the rows held hard (held_bounds).
void CondensedProblem::build_offsets() {
  const int nr = n_rows();
  std::vector<int> all(nr);
  for (int r = 0; r < nr; ++r) all[r] = r;
  build_offset_cache(row_x0_, row_u_, row_sc_, all, m_, cache_->offsets);
  detail::HeldRows& h = cache_->held;
  h = detail::HeldRows{};
  if (ns_ == 0) return;
  structure_.held_hard(h.lo, h.hi);
  const int nh = static_cast<int>(h.lo.size());
  std::vector<int> src(nh);
  h.ok = true;
  for (int r = 0; r < nh; ++r) {
    const int lo = h.lo[r], hi = h.hi[r];
    src[r] = hi >= 0 ? hi : lo;
    // a merged pair bounds one quantity: the same offset and scale on both sides
    if (lo >= 0 && hi >= 0 && lo != hi)
      h.ok = h.ok && row_sc_[lo] == row_sc_[hi] && row_x0_.row(lo) == row_x0_.row(hi) &&
             row_u_.row(lo) == row_u_.row(hi);
  }
  if (!h.ok) return;  // held_bounds() declines; the held QP takes the soft QP's bounds then
  build_offset_cache(row_x0_, row_u_, row_sc_, src, m_, h.offsets);
  h.lo_s.assign(nh, -kInf);
  h.hi_s.assign(nh, kInf);
  h.sc.assign(nh, 0.0);
  for (int r = 0; r < nh; ++r) h.sc[r] = row_sc_[src[r]];
  build_held_bounds();
}

void CondensedProblem::build_held_bounds() noexcept {
  detail::HeldRows& h = cache_->held;
  if (!h.ok) return;
  for (std::size_t r = 0; r < h.lo.size(); ++r) {
    h.lo_s[r] = h.lo[r] >= 0 ? row_lo_s_[h.lo[r]] : -kInf;
    h.hi_s[r] = h.hi[r] >= 0 ? row_hi_s_[h.hi[r]] : kInf;
  }
}

}  // namespace mpic
