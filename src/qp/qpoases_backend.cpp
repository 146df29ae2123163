#include "qpoases_backend.hpp"

#include <qpOASES.hpp>

#include <algorithm>

#include "validate.hpp"

namespace mpic {

QpOasesSolver::QpOasesSolver() = default;
QpOasesSolver::~QpOasesSolver() = default;

void QpOasesSolver::setup(const Eigen::MatrixXd& P, const Eigen::MatrixXd& G, const QpSettings& settings) {
  n_ = static_cast<int>(P.rows());
  nc_ = static_cast<int>(G.rows());
  settings_ = settings;
  P_ = P;  // qpOASES takes row-major dense arrays
  G_ = G;
  if (nc_ == 0) G_ = RowMatrixXd::Zero(1, n_);  // qpOASES wants a valid pointer
  lb_.resize(n_);
  ub_.resize(n_);
  lbA_.resize(std::max(nc_, 1));
  ubA_.resize(std::max(nc_, 1));
  ydual_.resize(n_ + std::max(nc_, 1));
  qp_ = std::make_unique<qpOASES::QProblem>(n_, nc_, qpOASES::HST_POSDEF);
  qpOASES::Options opt;
  opt.setToMPC();
  opt.printLevel = qpOASES::PL_NONE;
  qp_->setOptions(opt);
  initialized_ = false;
}

QpResult QpOasesSolver::solve(const Eigen::VectorXd& q, const Eigen::VectorXd& lb, const Eigen::VectorXd& ub,
                              const Eigen::VectorXd& lbA, const Eigen::VectorXd& ubA, Eigen::VectorXd& z,
                              Eigen::VectorXd& y) {
  const double big = qpOASES::INFTY;
  for (int i = 0; i < n_; ++i) {
    lb_[i] = std::max(lb[i], -big);
    ub_[i] = std::min(ub[i], big);
  }
  for (int j = 0; j < nc_; ++j) {
    lbA_[j] = std::max(lbA[j], -big);
    ubA_[j] = std::min(ubA[j], big);
  }
  qpOASES::int_t nwsr = settings_.max_iterations;
  qpOASES::returnValue rv;
  // the deadline as qpOASES's own time limit [s] (nullptr: none)
  qpOASES::real_t cputime = 0.0;
  qpOASES::real_t* limit = nullptr;
  if (deadline_.active()) {
    cputime = deadline_.at - deadline_.clock->now();
    if (!(cputime > 0.0)) {
      QpResult res;
      res.iterations = 0;
      res.status = QpStatus::kTimeLimit;
      return res;
    }
    limit = &cputime;
  }
  if (!initialized_) {
    rv = qp_->init(P_.data(), q.data(), G_.data(), lb_.data(), ub_.data(), lbA_.data(), ubA_.data(), nwsr, limit);
  } else {
    rv = qp_->hotstart(q.data(), lb_.data(), ub_.data(), lbA_.data(), ubA_.data(), nwsr, limit);
  }
  QpResult res;
  res.iterations = static_cast<int>(nwsr);
  if (rv == qpOASES::RET_MAX_NWSR_REACHED && limit && nwsr < settings_.max_iterations) {
    // stopped by the time limit: the homotopy point reached is a valid hot start, after init()
    // as well (the next call continues with hotstart(); starting init() over on every step
    // would cut each one in the factorization, which costs more than the budget)
    initialized_ = true;
    res.status = QpStatus::kTimeLimit;
    return res;
  }
  if (rv == qpOASES::SUCCESSFUL_RETURN) {
    initialized_ = true;
    qp_->getPrimalSolution(z.data());
    if (y.size() == n_ + nc_) {
      qp_->getDualSolution(ydual_.data());
      y = ydual_.head(n_ + nc_);  // qpOASES: P z + q = y_b + Gᵀ y_c
    }
    res.status = QpStatus::kOptimal;
    return res;
  }
  initialized_ = false;  // re-initialize on the next call
  if (rv == qpOASES::RET_MAX_NWSR_REACHED) {
    res.status = QpStatus::kIterationLimit;
  } else if (qp_->isInfeasible() || rv == qpOASES::RET_INIT_FAILED_INFEASIBILITY ||
             rv == qpOASES::RET_HOTSTART_STOPPED_INFEASIBILITY) {
    res.status = QpStatus::kInfeasible;
  } else {
    res.status = QpStatus::kError;
  }
  return res;
}

}  // namespace mpic
