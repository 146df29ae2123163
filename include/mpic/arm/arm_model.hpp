// mpic arm controller: the robot model (target mpic::arm).
//
// The model of the arm as the controller knows it: kinematic tree, inertias, rotor inertia
// (armature), joint friction and torque limits, the end-effector frame and, optionally, a tool
// that the model leaves out. Pinocchio holds it; this header needs Eigen only, so a program that
// includes it compiles without Pinocchio's headers.
//
// Allocation: every function of this class allocates; none of them is meant for the control
// loop. ArmController copies the model at construction.
#pragma once

#include <Eigen/Dense>

#include <memory>
#include <string>
#include <vector>

namespace mpic {

class ArmModel {
 public:
  /// Loads a URDF (.urdf) or MJCF (.xml, .mjcf) file with Pinocchio.
  /// ee_frame: the end-effector frame (URDF link or joint, MJCF body or site).
  /// locked_joints: joints held at their neutral value and removed from the model.
  /// lock_off_chain: also lock every joint that is not on the kinematic chain from the root to
  /// ee_frame (a gripper's fingers, another branch), so that the model's joints are the arm's,
  /// as the simulation's arm (mpic.model.arm.Arm) takes them; false keeps them (only
  /// locked_joints are locked).
  /// Throws std::invalid_argument naming the parameter (missing file, unknown frame or joint,
  /// unsupported joint type, no joint left); the message of an unknown frame lists the frames.
  ArmModel(const std::string& path, const std::string& ee_frame,
           const std::vector<std::string>& locked_joints = {}, bool lock_off_chain = true);
  /// A model written by Pinocchio's Model::saveToString() (text archive), e.g. prepared in
  /// Python (pinocchio.Model.saveToString()). Same Pinocchio version on both sides.
  static ArmModel from_serialized(const std::string& text, const std::string& ee_frame);
  /// A model without kinematics for `dof` joints: every ArmController step then needs the
  /// dynamics terms in ArmInput::dynamics (e.g. from a vendor library such as libfranka).
  static ArmModel external(int dof);

  ArmModel(const ArmModel& other);
  ArmModel& operator=(const ArmModel& other);
  ArmModel(ArmModel&&) noexcept;
  ArmModel& operator=(ArmModel&&) noexcept;
  ~ArmModel();

  int dof() const;                 ///< n: joint velocities, torques (= Pinocchio nv)
  int nq() const;                  ///< Pinocchio's configuration size (2 per continuous joint)
  bool has_kinematics() const;     ///< false for ArmModel::external
  const std::vector<std::string>& joint_names() const;  ///< the n arm joints, in order
  std::vector<std::string> frame_names() const;
  const std::string& ee_frame() const;

  /// Adds a frame rigidly attached to `parent_frame`, at placement (R, p) in that frame.
  void add_frame(const std::string& name, const std::string& parent_frame, const Eigen::Matrix3d& R,
                 const Eigen::Vector3d& p);
  /// Selects another end-effector frame.
  void set_ee_frame(const std::string& name);

  // Joint parameters, one entry per joint (setters validate size and sign).
  Eigen::VectorXd armature() const;          ///< rotor inertia added to diag(M) [kg m²]
  Eigen::VectorXd damping() const;           ///< viscous friction [N m s/rad]
  Eigen::VectorXd coulomb_friction() const;  ///< Coulomb friction [N m]
  Eigen::VectorXd torque_limits() const;     ///< |τ| bound [N m] (inf = none)
  Eigen::VectorXd position_lower() const;    ///< [rad]
  Eigen::VectorXd position_upper() const;    ///< [rad]
  /// |q̇| bound [rad/s] from the file (URDF <limit velocity>); kDefaultJointVelocity where the
  /// file has none (MJCF has no velocity limits; a URDF velocity of 0).
  Eigen::VectorXd velocity_limits() const;
  static constexpr double kDefaultJointVelocity = 1.0;  ///< [rad/s]
  /// Replaces the range (lower < upper per joint, ±inf = none); e.g. a vendor's ranges for an
  /// external model, which has none.
  void set_position_limits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper);
  void set_velocity_limits(const Eigen::VectorXd& v);  ///< > 0 per joint (inf = none)
  void set_armature(const Eigen::VectorXd& v);
  void set_damping(const Eigen::VectorXd& v);
  void set_coulomb_friction(const Eigen::VectorXd& v);
  void set_torque_limits(const Eigen::VectorXd& v);

  /// Takes a payload out of the model: its spatial inertia (mass [kg], centre of mass com [m]
  /// and rotational inertia about the com [kg m²], both in the coordinates of `frame`, default
  /// the end-effector frame) is subtracted from the body carrying `frame`, and the payload is
  /// declared as the tool (set_tool). Then feed the raw sensor wrench (robot on tool, at the ee
  /// point) to eq. 1 as ArmInput::wrench_ff: eq. 1 holds for the arm up to the sensor.
  void remove_payload(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& inertia,
                      const std::string& frame = "");
  /// Declares a tool that the model does not contain (mass [kg], com [m] in the ee frame). Its
  /// weight is fed forward while braking, when no measured wrench is trusted.
  void set_tool(double mass, const Eigen::Vector3d& com_in_ee);
  double tool_mass() const;
  Eigen::Vector3d tool_com() const;  ///< in the ee frame [m]
  bool payload_removed() const;

  /// Forward kinematics of a frame (default: ee) at joint angles q (n): (rotation, position) in
  /// the world. Setup-time query (allocates a workspace).
  std::pair<Eigen::Matrix3d, Eigen::Vector3d> frame_placement(const Eigen::VectorXd& q,
                                                                const std::string& frame = "") const;
  /// Pinocchio's text archive of the model (for from_serialized).
  std::string serialize() const;

  struct Impl;  ///< defined in src/arm/arm_model_impl.hpp (Pinocchio)
  const Impl& impl() const { return *impl_; }

 private:
  ArmModel();
  std::unique_ptr<Impl> impl_;
};

}  // namespace mpic
