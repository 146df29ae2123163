// mpic: SplitQp, the QP of eq. 23 split into independent axis-group QPs.
#include "qp_strategy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "validate.hpp"

namespace mpic {
namespace detail {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {


// Severity order used to merge the per-axis statuses of the decoupled path.
int severity(Status s) {
  switch (s) {
    case Status::kOptimal: return 0;
    case Status::kSoftConstraintsRelaxed: return 1;
    case Status::kInfeasible: return 2;
    case Status::kIterationLimit: return 3;
    case Status::kTimeLimit: return 3;
    case Status::kSolverError: return 4;
    default: return 5;
  }
}

}  // namespace

// ---------------------------------------------------------------- SplitQp
std::vector<std::vector<int>> group_axes(const Impedance& imp, const Limits& limits, const MatrixXd& R) {
  const int m = imp.dim();
  const bool diagonal = imp.is_diagonal() && (R - MatrixXd(R.diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
  std::vector<std::vector<int>> groups;
  if (!diagonal) {
    groups.emplace_back();
    for (int i = 0; i < m; ++i) groups.back().push_back(i);
    return groups;
  }
  // the axes a direction row touches: one group (the family has one slack); the others alone
  std::vector<char> touched(m, 0);
  const Eigen::MatrixXd& d = limits.velocity_directions;
  for (Eigen::Index j = 0; j < d.rows(); ++j)
    for (int i = 0; i < m && i < d.cols(); ++i)
      if (d(j, i) != 0.0) touched[i] = 1;
  std::vector<int> dir;
  for (int i = 0; i < m; ++i) {
    if (touched[i]) {
      if (dir.empty()) groups.emplace_back();
      dir.push_back(i);
    } else {
      groups.push_back({i});
    }
  }
  if (!dir.empty())
    for (auto& g : groups)
      if (g.empty()) g = dir;
  return groups;
}

void SplitQp::group_limits(const Limits& lim, std::size_t g, Limits& out) const noexcept {
  const std::vector<int>& A = groups_[g];
  for (std::size_t a = 0; a < A.size(); ++a) {
    const int i = A[a];
    for (const LimitField& f : kLimitFields) (out.*f.member)[a] = (lim.*f.member)[i];  // every per-axis field
  }
  for (const LimitFlag& f : kLimitFlags) out.*f.member = lim.*f.member;
  if (has_dirs_[g]) {  // (the same number of rows: checked by the callers)
    for (Eigen::Index j = 0; j < lim.velocity_directions.rows(); ++j)
      for (std::size_t a = 0; a < A.size(); ++a) out.velocity_directions(j, static_cast<Eigen::Index>(a)) =
          lim.velocity_directions(j, A[a]);
    out.velocity_direction_max = lim.velocity_direction_max;
  }
}

SplitQp::SplitQp(const CondensedProblem& full, const Impedance& imp, const Limits& limits, const MpicSettings& s,
                 std::vector<std::vector<int>> groups)
    : groups_(std::move(groups)) {
  const int L = resolve_lookahead(s, limits);
  for (const auto& A : groups_) group_size_.push_back(static_cast<int>(A.size()));
  for (std::size_t g = 0; g < groups_.size(); ++g) {
    const std::vector<int>& A = groups_[g];
    const int mg = static_cast<int>(A.size());
    bool dirs = false;
    for (Eigen::Index j = 0; j < limits.velocity_directions.rows(); ++j)
      for (int i : A) dirs = dirs || limits.velocity_directions(j, i) != 0.0;
    has_dirs_.push_back(dirs);
    Eigen::VectorXd Mi(mg), Di(mg), Ki(mg);
    MatrixXd W(mg, mg);
    for (int a = 0; a < mg; ++a) {
      Mi[a] = imp.mass()(A[a], A[a]);
      Di[a] = imp.damping()(A[a], A[a]);
      Ki[a] = imp.stiffness()(A[a], A[a]);
      for (int b = 0; b < mg; ++b) W(a, b) = full.R()(A[a], A[b]);
    }
    Limits Li(mg);
    if (dirs) {
      Li.velocity_directions = MatrixXd::Zero(limits.velocity_directions.rows(), mg);
      Li.velocity_direction_max = limits.velocity_direction_max;
    }
    group_limits(limits, g, Li);
    group_lim_.push_back(Li);
    gM_.push_back(MatrixXd::Zero(mg, mg));
    gD_.push_back(MatrixXd::Zero(mg, mg));
    gK_.push_back(MatrixXd::Zero(mg, mg));
    MpicSettings si = s;
    si.weight = W;
    si.decouple = 0;
    si.lookahead_steps = L;
    si.max_force_jump = std::numeric_limits<double>::infinity();
    const Impedance imp_i = Impedance::diagonal(Mi, Di, Ki);
    axis_problem_.push_back(std::make_unique<CondensedProblem>(make_problem(imp_i, Li, si)));
    const CondensedProblem& sub = *axis_problem_.back();
    axes_.push_back(std::make_unique<CoupledQp>(sub, imp_i, Li, si, false));
    axis_imp_.push_back(imp_i);
    MpicInput ai;
    ai.x0 = VectorXd::Zero(3 * mg);
    ai.u_prev = VectorXd::Zero(mg);
    ai.x_ref = RowMatrixXd::Zero(sub.horizon(), 3 * mg);
    ai.u_ref = RowMatrixXd::Zero(sub.horizon(), mg);
    axis_in_.push_back(ai);
    MpicOutput ao;
    ao.u = VectorXd::Zero(mg);
    ao.du = VectorXd::Zero(sub.n_du());
    ao.x_pred = RowMatrixXd::Zero(sub.horizon(), 3 * mg);
    ao.slack_variables = VectorXd::Zero(sub.n_slack());
    axis_out_.push_back(ao);
    // the slack entries of the point do not change from step to step
    axis_zu_.push_back(VectorXd::Zero(sub.n_var()));
    axis_zu_.back().tail(sub.n_slack()).setConstant(sub.unconstrained_slack());
    // map the group's slacks onto the slack order of the full problem (same family; same axis,
    // or the direction family's one slack)
    std::vector<int> map;
    for (int j = 0; j < sub.n_slack(); ++j) {
      RowKind kind = RowKind::kVelocity;
      int axis = 0;
      for (const auto& r : sub.rows())
        if (r.slack == j) kind = r.kind, axis = r.axis;
      int slack = 0;
      for (const auto& r : full.rows())
        if (r.slack >= 0 && r.kind == kind && (kind == RowKind::kVelocityDirection || r.axis == A[axis]))
          slack = r.slack;
      map.push_back(slack);
    }
    slack_map_.push_back(map);
  }
  // spread the groups' periodic cold starts over different steps
  const int ng = static_cast<int>(axes_.size());
  for (int g = 0; g < ng; ++g) axes_[g]->set_cold_start_phase(g * DualActiveSetSolver::cold_start_period() / ng);
  // the full problem computes every group's unconstrained point when all of them take one
  take_zu_ = true;
  for (auto& a : axes_) take_zu_ = take_zu_ && a->takes_unconstrained_point();
  zu_.setZero(full.n_var());
  full_ws_ = full.make_workspace();
}

int SplitQp::max_iterations() const {
  int n = 0;
  for (const auto& a : axes_) n = std::max(n, a->max_iterations());
  return n;
}

bool SplitQp::set_impedance(CondensedProblem& p, const Impedance& imp) noexcept {
  // every group's own problems and solvers; the full problem only keeps K for the fallback
  // and the joint rollout, its O((mH)³) terms are deferred to their next use
  bool ok = true;
  for (std::size_t g = 0; g < axes_.size(); ++g) {
    const std::vector<int>& A = groups_[g];
    for (std::size_t a = 0; a < A.size(); ++a)
      for (std::size_t b = 0; b < A.size(); ++b) {
        gM_[g](a, b) = imp.mass()(A[a], A[b]);
        gD_[g](a, b) = imp.damping()(A[a], A[b]);
        gK_[g](a, b) = imp.stiffness()(A[a], A[b]);
      }
    ok = axis_imp_[g].assign(gM_[g], gD_[g], gK_[g]) && ok;
    ok = axes_[g]->set_impedance(*axis_problem_[g], axis_imp_[g]) && ok;
  }
  return p.set_impedance(imp, true) && ok;
}

bool SplitQp::set_limit_values(CondensedProblem& p, const Limits& lim) noexcept {
  bool ok = p.set_limit_values(lim);
  for (std::size_t g = 0; g < axes_.size(); ++g) {
    if (has_dirs_[g] && lim.velocity_directions.rows() != group_lim_[g].velocity_directions.rows()) {
      ok = false;  // other direction rows: not an in-place change
      continue;
    }
    group_limits(lim, g, group_lim_[g]);
    ok = axes_[g]->set_limit_values(*axis_problem_[g], group_lim_[g], -1) && ok;
  }
  return ok;
}

void SplitQp::reset() {
  for (auto& a : axes_) a->reset();
}

void SplitQp::set_deadline(const Deadline& d) {
  for (auto& a : axes_) a->set_deadline(d);
}

void SplitQp::set_max_iterations(int n) {
  for (auto& a : axes_) a->set_max_iterations(n);
}

void SplitQp::invalidate_plan(bool axes) noexcept {
  if (axes)
    for (auto& a : axes_) a->invalidate_plan(true);
}

void SplitQp::take_run_state(const QpStrategy& from) noexcept {
  const SplitQp* o = from.split();
  if (!o || o->axes_.size() != axes_.size()) return;
  for (std::size_t i = 0; i < axes_.size(); ++i) axes_[i]->take_run_state(*o->axes_[i]);
}

Status SplitQp::solve(const CondensedProblem& p, const VectorXd& x0, const MpicInput& in, MpicOutput& out,
                      StepReport& rep) noexcept {
  const int m = p.m(), H = p.horizon();
  Status st = Status::kOptimal;
  out.iterations = 0;
  out.active_constraints = 0;
  out.slack = 0.0;
  const int n = 3 * m;
  const double* xr = in.x_ref.data();  // row-major H × 3m
  const double* ur = in.u_ref.data();  // row-major H × m
  // The unconstrained points of all groups in one pass (their recursions side by side); the
  // groups then need only stage 0 of the reference (for their fallback).
  if (take_zu_) p.unconstrained_point(x0, in.u_prev, in.x_ref, in.u_ref, zu_, full_ws_);
  const int Hr = take_zu_ ? 1 : H;
  const std::size_t ng = axes_.size();
  for (std::size_t g = 0; g < ng; ++g) {
    const int mg = group_size_[g];
    const int* A = groups_[g].data();
    CoupledQp& a = *axes_[g];
    MpicInput& ai = axis_in_[g];
    MpicOutput& ao = axis_out_[g];
    // the group's data (its x0 is the checked state): x = [ṗ; p; f] of its axes
    double* ax0 = ai.x0.data();
    double* axr = ai.x_ref.data();
    double* aur = ai.u_ref.data();
    if (mg == 1) {                     // one axis (the common case: its own short loop)
      const int i = A[0];
      ax0[0] = x0[i];
      ax0[1] = x0[m + i];
      ax0[2] = x0[2 * m + i];
      ai.u_prev[0] = in.u_prev[i];
      for (int k = 0; k < Hr; ++k) {
        const double* row = xr + static_cast<std::ptrdiff_t>(k) * n;
        axr[3 * k] = row[i];
        axr[3 * k + 1] = row[m + i];
        axr[3 * k + 2] = row[2 * m + i];
        aur[k] = ur[static_cast<std::ptrdiff_t>(k) * m + i];
      }
      if (take_zu_) {
        double* azu = axis_zu_[g].data();  // its slack entries are set at setup
        for (int k = 0; k < H; ++k) azu[k] = zu_[k * m + i];
      }
    } else {
      double* azu = axis_zu_[g].data();
      for (int j = 0; j < mg; ++j) {
        const int i = A[j];
        ax0[j] = x0[i];
        ax0[mg + j] = x0[m + i];
        ax0[2 * mg + j] = x0[2 * m + i];
        ai.u_prev[j] = in.u_prev[i];
        for (int k = 0; k < Hr; ++k) {
          const double* row = xr + static_cast<std::ptrdiff_t>(k) * n;
          axr[3 * mg * k + j] = row[i];
          axr[3 * mg * k + mg + j] = row[m + i];
          axr[3 * mg * k + 2 * mg + j] = row[2 * m + i];
          aur[k * mg + j] = ur[static_cast<std::ptrdiff_t>(k) * m + i];
        }
        if (take_zu_)
          for (int k = 0; k < H; ++k) azu[k * mg + j] = zu_[k * m + i];
      }
    }
    StepReport ar;
    const Status si = a.solve_from(*axis_problem_[g], ai.x0, ai, ao, take_zu_ ? &axis_zu_[g] : nullptr, ar);
    if (severity(si) > severity(st) || (si == Status::kTimeLimit && st == Status::kIterationLimit)) st = si;
    rep.shifted = rep.shifted || ar.shifted;
    rep.relaxed = rep.relaxed || ar.relaxed;
    rep.safe_cut = rep.safe_cut || ar.safe_cut;
    rep.cut_phase = std::max(rep.cut_phase, ar.cut_phase);
    if (!(rep.cut_at <= ar.cut_at)) rep.cut_at = std::isnan(ar.cut_at) ? rep.cut_at : ar.cut_at;  // the first cut
    rep.fell_back = rep.fell_back || (!is_solved(si) && !ar.shifted && !ar.relaxed && !ar.safe_cut);
    out.iterations += ao.iterations;
    out.active_constraints = (out.active_constraints < 0 || ao.active_constraints < 0)
                                 ? -1 : out.active_constraints + ao.active_constraints;
    if (ao.slack > out.slack) out.slack = ao.slack;
    const double* adu = ao.du.data();
    double* du = out.du.data();
    if (mg == 1) {
      const int i = A[0];
      out.u[i] = ao.u[0];
      for (int k = 0; k < H; ++k) du[k * m + i] = adu[k];
    } else {
      for (int j = 0; j < mg; ++j) {
        const int i = A[j];
        out.u[i] = ao.u[j];
        for (int k = 0; k < H; ++k) du[k * m + i] = adu[k * mg + j];
      }
    }
    const std::vector<int>& map = slack_map_[g];
    const int nsv = static_cast<int>(out.slack_variables.size());  // an older output may be shorter
    for (size_t j = 0; j < map.size(); ++j)
      if (map[j] < nsv) out.slack_variables[map[j]] = ao.slack_variables[j];
  }
  // x_pred once for all groups (the groups skip theirs): the per-axis rollouts of predict() are
  // independent, so this is the groups' own prediction, also where a group fell back
  p.predict(x0, in.u_prev, out.du, out.x_pred);
  return st;
}


}  // namespace detail
}  // namespace mpic
