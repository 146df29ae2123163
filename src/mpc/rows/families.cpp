// mpic: the constraint families of the condensed problem in the order of their rows, and what
// they share (the extended prediction, the row sink, the checks of a per-axis box).
#include "mpc/rows/row_family.hpp"

#include <algorithm>
#include <cmath>

namespace mpic {
namespace detail {

extern const RowFamily kVelocityRows, kPositionRows, kAccelerationRows, kVelocityDirectionRows, kDeltaUBox;

// The order of the QP's rows and slacks (eq. 25): a new family goes in here.
const RowFamily* const kRowFamilies[] = {&kVelocityRows, &kPositionRows, &kAccelerationRows, &kVelocityDirectionRows,
                                         &kDeltaUBox};
const int kRowFamilyCount = static_cast<int>(sizeof(kRowFamilies) / sizeof(kRowFamilies[0]));

ExtendedPrediction extend_prediction(const DiscreteModel& model, const Eigen::MatrixXd& Sx, const Eigen::MatrixXd& Su,
                                     const Eigen::MatrixXd& Sdu, const Eigen::MatrixXd& T, int m, int H, int L) {
  using Eigen::MatrixXd;
  const MatrixXd& A = model.A;
  const MatrixXd& B = model.B;
  const int n = 3 * m, nu = m * H, Hc = H + L;
  ExtendedPrediction e;
  e.Sx = MatrixXd::Zero(n * (Hc + 1), n);
  e.Su = MatrixXd::Zero(n * (Hc + 1), m);
  e.Sdu = MatrixXd::Zero(n * (Hc + 1), nu);
  e.Sx.topRows(n * (H + 1)) = Sx;
  e.Su.topRows(n * (H + 1)) = Su;
  e.Sdu.topRows(n * (H + 1)) = Sdu;
  for (int k = H; k < Hc; ++k) {  // x_{k+1} = A x_k + B u_k (eq. 13), u_k = u_{H−1}
    e.Sx.middleRows((k + 1) * n, n) = A * e.Sx.middleRows(k * n, n);
    e.Su.middleRows((k + 1) * n, n) = A * e.Su.middleRows(k * n, n) + B;
    e.Sdu.middleRows((k + 1) * n, n) = A * e.Sdu.middleRows(k * n, n) + B * T.middleRows((H - 1) * m, m);
  }
  const int stride = std::max(1, (L + 7) / 8);  // at most ~8 look-ahead rows per bound
  for (int k = 1; k <= H; ++k) e.state_steps.push_back(k);
  for (int k = H + stride; k <= Hc; k += stride) e.state_steps.push_back(k);
  return e;
}

void RowSink::add(RowKind kind, int axis, int step, int slack, const Eigen::VectorXd& a, const Eigen::VectorXd& ox,
                  const Eigen::VectorXd& ou, double lo, double hi, double s1) {
  const double nrm = a.norm();
  if (!(nrm > 0.0)) return;  // does not depend on Δu (cannot happen for the families here)
  ConstraintRow cr{kind, axis, step, slack, 0, 1.0 / nrm, s1};
  auto push = [&](int side) {
    cr.side = side;
    out_.push_back({cr, a, ox, ou, lo, hi, family});
  };
  if (slack < 0) {
    push(0);
  } else {
    if (std::isfinite(lo)) push(+1);
    if (std::isfinite(hi)) push(-1);
  }
}

bool same_finite(const Eigen::VectorXd& mine, const Eigen::VectorXd& next, int axis, const char* name,
                 std::string* why) {
  const Eigen::Index want = axis < 0 ? mine.size() : 1;
  for (Eigen::Index i = 0; i < want; ++i) {
    const double a = mine[i], b = next[axis < 0 ? i : axis];
    if (std::isnan(b) || std::isfinite(a) != std::isfinite(b)) {
      if (why)
        *why = std::string(name) + "[" + std::to_string(axis < 0 ? i : axis) + "] " +
               (std::isnan(b) ? std::string("is NaN")
                              : std::string("turns ") + (std::isfinite(b) ? "finite" : "infinite") +
                                    " (a row is added or removed)");
      return false;
    }
  }
  return true;
}

void take_values(Eigen::VectorXd& mine, const Eigen::VectorXd& next, int axis) noexcept {
  if (axis < 0)
    mine = next;  // the same size (same_rows): no allocation
  else
    mine[0] = next[axis];
}

std::string limits_change_reason(const Limits& now, const Limits& next) {
  for (int f = 0; f < kRowFamilyCount; ++f) {
    const RowFamily& fam = *kRowFamilies[f];
    if (fam.soft != nullptr && now.*fam.soft != next.*fam.soft) return std::string(limit_flag_name(fam.soft)) + " changes";
  }
  std::string why;
  for (int f = 0; f < kRowFamilyCount; ++f)
    if (!kRowFamilies[f]->same(now, next, -1, &why)) return why;
  return "";
}

}  // namespace detail
}  // namespace mpic
