// Private: the Pinocchio side of mpic::ArmModel (included by the arm sources only).
#pragma once

#include "mpic/arm/arm_model.hpp"

#include <pinocchio/multibody.hpp>

#include <string>
#include <vector>

namespace mpic {

struct ArmModel::Impl {
  pinocchio::Model model;   // empty for ArmModel::external
  bool kinematic = true;
  int n = 0;                // nv
  std::string ee_frame;
  pinocchio::FrameIndex ee_id = 0;
  std::vector<std::string> joint_names;
  // per joint (1..njoints−1 of the model): first configuration and velocity index, and whether
  // the joint is continuous (Pinocchio stores cos θ, sin θ: nq = 2, nv = 1)
  std::vector<int> idx_q, idx_v;
  std::vector<char> continuous;
  // joint parameters (also written into the Pinocchio model where its algorithms use them)
  Eigen::VectorXd armature, damping, coulomb, tau_max;
  // joint range [rad] (±inf = none) and velocity limit [rad/s] (the file's, or the default)
  Eigen::VectorXd q_lower, q_upper, v_max;
  double tool_mass = 0.0;
  Eigen::Vector3d tool_com = Eigen::Vector3d::Zero();  // in the ee frame

  /// Reads joint layout and parameters from `model`, checks the joint types and selects ee.
  void init_from_model(const std::string& ee, const std::string& what);
  void select_ee(const std::string& name);
  /// The frame called `name`; where a joint and a link share it (legal in URDF), the link's.
  /// Throws std::invalid_argument naming `what` (and the frames) when none or several others.
  pinocchio::FrameIndex frame_id(const std::string& name, const std::string& what) const;
  /// Joint angles (n) -> Pinocchio configuration (nq). No allocation.
  template <class In, class Out>
  void configuration(const In& q, Out& qpin) const {
    for (std::size_t j = 0; j < idx_q.size(); ++j) {
      const double th = q[idx_v[j]];
      if (continuous[j]) {
        qpin[idx_q[j]] = std::cos(th);
        qpin[idx_q[j] + 1] = std::sin(th);
      } else {
        qpin[idx_q[j]] = th;
      }
    }
  }
};

}  // namespace mpic
