// mpic::ArmController's private parts shared by its source files (src/arm/arm_controller*.cpp):
// the Pinocchio workspace (ArmController::Kinematics) and small helpers of the step.
#pragma once

#include "mpic/arm/arm_controller.hpp"

#include "../validate.hpp"
#include "arm_model_impl.hpp"

#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/spatial.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace mpic {
namespace arm_internal {

inline constexpr double kGravity[3] = {0.0, 0.0, -9.81};  // [m/s²], world

template <class V>
bool all_finite(const V& v, double bound) {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (!(std::abs(v.data()[i]) <= bound)) return false;
  return true;
}

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Pinocchio's configuration of the neutral pose (cos θ = 1, sin θ = 0 for continuous joints).
inline Eigen::VectorXd neutral_configuration(const ArmModel::Impl& m) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(m.model.nq);
  for (std::size_t j = 0; j < m.idx_q.size(); ++j)
    if (m.continuous[j]) q[m.idx_q[j]] = 1.0;
  return q;
}

}  // namespace arm_internal

/// Pinocchio workspace of one controller.
struct ArmController::Kinematics {
  explicit Kinematics(const ArmModel::Impl& m)
      : arm(m), data(m.model), qpin(arm_internal::neutral_configuration(m)), zero(Eigen::VectorXd::Zero(m.n)) {}
  const ArmModel::Impl& arm;  // owned by ArmController::model_
  pinocchio::Data data;
  Eigen::VectorXd qpin, zero;

  /// Fills every term of eqs. 1–3 at (q, q̇). No allocation. G only when `gravity`.
  void update(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, TaskDynamics& d, bool gravity) {
    const auto& m = arm.model;
    arm.configuration(q, qpin);
    pinocchio::crba(m, data, qpin, pinocchio::Convention::LOCAL);  // M with armature (upper triangle)
    pinocchio::nonLinearEffects(m, data, qpin, dq);                // C(q, q̇) q̇ + G(q)
    if (gravity) pinocchio::computeGeneralizedGravity(m, data, qpin);
    pinocchio::forwardKinematics(m, data, qpin, dq, zero);         // q̈ = 0: the drift J̇ q̇ (eq. 3)
    pinocchio::computeJointJacobians(m, data);                     // at the placements just computed
    const auto& X = pinocchio::updateFramePlacement(m, data, arm.ee_id);
    d.J.setZero();
    pinocchio::getFrameJacobian(m, data, arm.ee_id, pinocchio::LOCAL_WORLD_ALIGNED, d.J);
    d.Jdot_qdot =
        pinocchio::getFrameClassicalAcceleration(m, data, arm.ee_id, pinocchio::LOCAL_WORLD_ALIGNED).toVector();
    pinocchio::cholesky::decompose(m, data);                       // M = U D Uᵀ
    pinocchio::cholesky::computeMinv(m, data, d.Minv);             // M⁻¹ from the factor
    // Pinocchio fills the upper triangles only
    d.M.triangularView<Eigen::Upper>() = data.M.triangularView<Eigen::Upper>();
    d.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
    d.Minv.triangularView<Eigen::StrictlyLower>() = d.Minv.transpose().triangularView<Eigen::StrictlyLower>();
    d.nle = data.nle;
    if (gravity) d.gravity = data.g;
    d.position = X.translation();
    d.rotation = X.rotation();
  }
};

}  // namespace mpic
