// mpic: a constraint family of the condensed problem (internal header): the rows one kind of
// limit adds to the QP of eq. 25, built at setup, their bounds per tick, and what makes them
// change. One family per file in src/mpc/rows/, listed in order in families.cpp.
#pragma once

#include <string>
#include <vector>

#include "mpic/detail/row_structure.hpp"
#include "mpic/mpc/limits.hpp"
#include "mpic/mpc/prediction.hpp"

namespace mpic {
namespace detail {

// The prediction of eq. 13 extended by L look-ahead stages H+1..H+L with the last planned input
// held (Δu_k = 0 for k ≥ H), and the stages whose states are bounded.
struct ExtendedPrediction {
  Eigen::MatrixXd Sx, Su, Sdu;   // 3m(H+L+1) × (3m, m, mH)
  std::vector<int> state_steps;  // 1..H, then every stride-th look-ahead stage
};

ExtendedPrediction extend_prediction(const DiscreteModel& model, const Eigen::MatrixXd& Sx, const Eigen::MatrixXd& Su,
                                     const Eigen::MatrixXd& Sdu, const Eigen::MatrixXd& T, int m, int H, int L);

// One physical row y = a·Δu + ox·x0 + ou·u_{−1}, bounded by lo/hi, and the family that made it.
struct PendingRow {
  ConstraintRow row;
  Eigen::VectorXd a, ox, ou;
  double lo, hi;
  int family;
};

// What a family's builder gets: the limits, the prediction and the row list to append to.
class RowSink {
 public:
  RowSink(const Limits& lim, const ExtendedPrediction& e, const Eigen::MatrixXd& T, int m, int H, double dt, int& ns,
          std::vector<PendingRow>& out)
      : lim(lim), pred(e), T(T), m(m), H(H), dt(dt), ns_(ns), out_(out) {}
  const Limits& lim;
  const ExtendedPrediction& pred;
  const Eigen::MatrixXd& T;  // u_k = u_{−1} + T_k Δu
  const int m, H;
  const double dt;
  int family = 0;  // index of the family being built (set by the caller)

  /// A new slack variable for a soft family (its index), or −1 for a hard one.
  int new_slack(bool soft) { return soft ? ns_++ : -1; }
  /// One physical row y = a·Δu + ox·x0 + ou·u_{−1} bounded by lo/hi; s1 = ∂y_1/∂Δu_0 of the
  /// family is the slack unit (see CondensedProblem::build_rows). A soft row is split into its
  /// finite sides (one slack for both), a hard one stays two-sided.
  void add(RowKind kind, int axis, int step, int slack, const Eigen::VectorXd& a, const Eigen::VectorXd& ox,
           const Eigen::VectorXd& ou, double lo, double hi, double s1);

 private:
  int& ns_;
  std::vector<PendingRow>& out_;
};

/// A constraint family. `build` appends its rows at setup (in order: the order of the QP's rows
/// and slacks); `values` gives the physical bounds of one of its rows from the limits (per tick:
/// set_limit_values); `same` says whether other limits keep its rows (the pattern of finite
/// bounds, the rows of G), and why not when `why` is given (`axis` ≥ 0: entry `axis` of `next`
/// against a one-axis problem, as CondensedProblem::same_rows); `take` copies its bound values
/// from `next` (same rows: no allocation). `soft` is its Limits flag (kLimitFlags), if it has one.
/// A per-axis box family takes values/same/take from BoxFields (box_rows.hpp).
struct RowFamily {
  const char* name;
  void (*build)(RowSink& rows);
  void (*values)(const Limits& lim, int axis, double& lo, double& hi) noexcept;
  bool (*same)(const Limits& mine, const Limits& next, int axis, std::string* why);
  void (*take)(Limits& mine, const Limits& next, int axis) noexcept;
  bool Limits::*soft;  // nullptr: always hard
};

/// The families in the order of their rows (families.cpp).
extern const RowFamily* const kRowFamilies[];
extern const int kRowFamilyCount;

/// Why `next` has other rows than `now` ("" when the rows stay): the soft flags, then each family.
std::string limits_change_reason(const Limits& now, const Limits& next);

/// The shared check of a per-axis box field: the same pattern of finite entries (and no NaN).
bool same_finite(const Eigen::VectorXd& mine, const Eigen::VectorXd& next, int axis, const char* name,
                 std::string* why);
/// Entry-wise copy of a per-axis box field (axis ≥ 0: entry `axis` of next into entry 0).
void take_values(Eigen::VectorXd& mine, const Eigen::VectorXd& next, int axis) noexcept;

}  // namespace detail
}  // namespace mpic
