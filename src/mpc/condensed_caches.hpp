// mpic: the speed caches of CondensedProblem (private; built at setup and by set_impedance,
// no allocation afterwards; the workspace is the caller's CondensedWorkspace). Internal header.
#pragma once

#include <Eigen/Dense>
#include <vector>

namespace mpic {
namespace detail {

/// The closed-loop rollout of CondensedProblem::unconstrained_point (eq. 13 under eq. 14), from
/// K (build_rollout_caches; set_impedance rebuilds it in place).
struct RolloutCache {
  bool k_diag = false;    // m > 1 and K has diagonal blocks: kdiag = [k_v; k_p; k_f]
  Eigen::VectorXd kdiag;  // 3m
  double acl[4] = {0, 0, 0, 0};  // m = 1: A_cl (row-major)
  double b11 = 0, b12 = 0, b21 = 0, b22 = 0, e1 = 0, e2 = 0;  // m = 1: A_cl², A_cl b
};

/// The free-response offsets Ω[x0; u_{−1}] of the rows (eq. 25) for CondensedProblem::bounds.
struct OffsetCache {
  // as sparse rows over [x0; u_{−1}]
  std::vector<int> off_ptr, off_idx;
  std::vector<double> off_val;
  bool off3 = false;            // every row has ≤ 3 nonzeros: the fixed-width form below
  std::vector<int> off3_idx;    // 3 per row (padded with index 0, value 0)
  std::vector<double> off3_val;
  Eigen::MatrixXd off_one;      // m = 1: scale × [row_x0 row_u] (nr × 4)
};

/// The rows of the same QP with its soft rows held hard (RowStructure::held_hard), for
/// CondensedProblem::held_bounds: the offsets of the held rows and their scaled bounds.
struct HeldRows {
  bool ok = false;          // built, and the two sides of every merged pair share one offset
  std::vector<int> lo, hi;  // per held row: the row of its lower / upper side (−1: none)
  OffsetCache offsets;      // per held row: that of the row of its upper side, else its lower
  std::vector<double> lo_s, hi_s, sc;  // scale·lo of the lower side (−inf: none), scale·hi, scale
};

struct CondensedCaches {
  std::vector<int> row_family;  // per row: its family (index into kRowFamilies, rows/families.cpp)
  RolloutCache rollout;
  OffsetCache offsets;
  HeldRows held;
};

}  // namespace detail
}  // namespace mpic
