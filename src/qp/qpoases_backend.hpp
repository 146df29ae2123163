// qpOASES 3.2 backend (the paper's solver). Internal header.
#pragma once

#include "mpic/qp/qp_solver.hpp"

#include <memory>

namespace qpOASES {
class QProblem;
}

namespace mpic {

/// qpOASES QProblem with MPC options, initialized on the first solve and hot-started from
/// the previous active set afterwards. After a failed solve the next one re-initializes.
/// With a Deadline (set_deadline) qpOASES gets the time left as its own limit (the cputime
/// argument of init/hotstart, measured by qpOASES); a solve it stops there returns
/// QpStatus::kTimeLimit, and the next one hot-starts from the homotopy point it reached.
class QpOasesSolver final : public QpSolver {
 public:
  QpOasesSolver();
  ~QpOasesSolver() override;
  void setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) override;
  QpResult solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                 const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                 Eigen::VectorXd& y) override;
  void reset() override { initialized_ = false; }
  const char* name() const override { return "qpoases"; }
  /// The paper's solver, kept as the paper has it for the cross-checks: it solves every QP
  /// as written (no hard-first) and an infeasible QP falls back on the clamped IC law (no
  /// relaxed-hard QP); its hotstart may allocate.
  QpCapabilities capabilities() const noexcept override {
    QpCapabilities c;
    c.hard_first = c.relaxed_hard = c.allocation_free = false;
    return c;
  }
  void set_max_iterations(int n) override { settings_.max_iterations = n; }
  void set_deadline(const Deadline& d) override { deadline_ = d; }

 private:
  Deadline deadline_;
  int n_ = 0, nc_ = 0;
  QpSettings settings_;
  RowMatrixXd P_, G_;
  Eigen::VectorXd lb_, ub_, lbA_, ubA_, ydual_;
  std::unique_ptr<qpOASES::QProblem> qp_;
  bool initialized_ = false;
};

}  // namespace mpic
