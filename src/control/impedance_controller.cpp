// mpic: the impedance controller (eq. 6, 8, 14).
#include "mpic/control/controller.hpp"

#include <string>

#include "qp_strategy.hpp"
#include "validate.hpp"

namespace mpic {

using Eigen::VectorXd;

// ---------------------------------------------------------------- IC (eq. 6, 8, 14)
ImpedanceController::ImpedanceController(const Impedance& imp) : imp_(imp), m_(imp.dim()), K_(imp.gain()) {}

void ImpedanceController::set_impedance(const Impedance& imp) {
  if (imp.dim() != m_)
    detail::fail("impedance: dimension " + std::to_string(imp.dim()) + ", the controller has m = " + std::to_string(m_));
  imp_.assign(imp);
  K_ = imp_.gain();
}

Status ImpedanceController::update(const Eigen::Ref<const VectorXd>& x0, const Eigen::Ref<const VectorXd>& x_ref,
                                   const Eigen::Ref<const VectorXd>& u_ref, Eigen::Ref<VectorXd> u) const noexcept {
  if (x0.size() != 3 * m_ || x_ref.size() != 3 * m_ || u_ref.size() != m_ || u.size() != m_) {
    if (u.size() == m_) u.setZero();  // the safe command: no acceleration
    return Status::kInvalidInput;
  }
  // u = u^r + K (x^r − x)   (eq. 8); with x^r = [ṗ_r; p_r; 0] this is eq. 6.
  u = u_ref;
  u.noalias() += K_ * x_ref;
  u.noalias() -= K_ * x0;
  if (!detail::all_finite(u.data(), u.size())) {
    u.setZero();
    return Status::kInvalidInput;
  }
  return Status::kOptimal;
}

}  // namespace mpic
