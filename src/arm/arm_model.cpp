// mpic::ArmModel: loading (URDF, MJCF, Pinocchio archive), joint locking, frames, joint
// parameters and the tool. Setup time only.
#include "arm_model_impl.hpp"

#include "../validate.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/parsers/mjcf.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

namespace mpic {

using detail::fail;

namespace {

std::string lower_suffix(const std::string& path) {
  const auto dot = path.find_last_of('.');
  std::string s = dot == std::string::npos ? "" : path.substr(dot);
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

std::vector<std::string> all_frames(const pinocchio::Model& m) {
  std::vector<std::string> v;
  for (const auto& f : m.frames) v.push_back(f.name);
  return v;
}

void check_vector(const std::string& name, const Eigen::VectorXd& v, int n, bool positive) {
  detail::check_size(name, v.size(), n);
  for (int i = 0; i < n; ++i) {
    if (std::isnan(v[i]) || (positive ? !(v[i] > 0.0) : !(v[i] >= 0.0)))
      fail(name + "[" + std::to_string(i) + "]: must be " + (positive ? "> 0" : ">= 0") + ", got " +
           detail::num(v[i]));
    if (!positive && !std::isfinite(v[i])) fail(name + "[" + std::to_string(i) + "]: must be finite");
  }
}

}  // namespace

void ArmModel::Impl::init_from_model(const std::string& ee, const std::string& what) {
  kinematic = true;
  n = model.nv;
  if (n < 1) fail(what + ": the model has no joints");
  joint_names.clear();
  idx_q.clear();
  idx_v.clear();
  continuous.clear();
  for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j) {
    const int nq = model.nqs[j], nv = model.nvs[j];
    if (nv == 0) continue;  // e.g. a mimic joint: follows another one
    if (!(nv == 1 && (nq == 1 || nq == 2)))
      fail(what + ": joint '" + model.names[j] + "' has nq=" + std::to_string(nq) + ", nv=" + std::to_string(nv) +
           " (only revolute, continuous and prismatic joints are supported; lock it with locked_joints)");
    joint_names.push_back(model.names[j]);
    idx_q.push_back(model.idx_qs[j]);
    idx_v.push_back(model.idx_vs[j]);
    continuous.push_back(nq == 2 ? 1 : 0);
  }
  armature = model.armature;
  damping = model.damping;
  coulomb = model.friction;
  tau_max = model.effortLimit;
  for (int i = 0; i < n; ++i)
    if (!(tau_max[i] > 0.0)) tau_max[i] = std::numeric_limits<double>::infinity();
  model.effortLimit = tau_max;
  // range and velocity limit: the file's; a continuous joint, or a bound beyond 1e10, has none;
  // a velocity limit the file leaves out (0, inf, Pinocchio's "none") takes the default
  const double inf = std::numeric_limits<double>::infinity();
  q_lower = Eigen::VectorXd::Constant(n, -inf);
  q_upper = Eigen::VectorXd::Constant(n, inf);
  v_max = Eigen::VectorXd::Constant(n, ArmModel::kDefaultJointVelocity);
  for (std::size_t j = 0; j < idx_q.size(); ++j) {
    const int iv = idx_v[j];
    const double vl = model.velocityLimit[iv];
    if (vl > 0.0 && vl < 1e3) v_max[iv] = vl;
    if (continuous[j]) continue;
    const double lo = model.lowerPositionLimit[idx_q[j]], hi = model.upperPositionLimit[idx_q[j]];
    if (std::isfinite(lo) && std::isfinite(hi) && lo < hi && std::abs(lo) < 1e10 && std::abs(hi) < 1e10) {
      q_lower[iv] = lo;
      q_upper[iv] = hi;
    }
  }
  select_ee(ee);
}

pinocchio::FrameIndex ArmModel::Impl::frame_id(const std::string& name, const std::string& what) const {
  std::vector<pinocchio::FrameIndex> hits;
  for (pinocchio::FrameIndex i = 0; i < model.frames.size(); ++i)
    if (model.frames[i].name == name) hits.push_back(i);
  if (hits.empty()) fail(what + "='" + name + "': no such frame (frames: " + joined(all_frames(model)) + ")");
  if (hits.size() == 1) return hits[0];
  for (auto i : hits)
    if (model.frames[i].type == pinocchio::BODY) return i;  // a link and a joint of one name: the link
  std::string kinds;
  for (auto i : hits) {
    const auto t = model.frames[i].type;
    kinds += std::string(kinds.empty() ? "" : ", ") +
             (t == pinocchio::JOINT ? "a joint" : t == pinocchio::FIXED_JOINT ? "a fixed joint"
              : t == pinocchio::SENSOR ? "a sensor" : "an operational frame");
  }
  fail(what + "='" + name + "': " + std::to_string(hits.size()) + " frames have this name (" + kinds +
       ") and none is a link; rename one in the model file");
}

void ArmModel::Impl::select_ee(const std::string& name) {
  ee_id = frame_id(name, "ee_frame");
  ee_frame = name;
}

ArmModel::ArmModel() : impl_(std::make_unique<Impl>()) {}
ArmModel::ArmModel(const ArmModel& o) : impl_(std::make_unique<Impl>(*o.impl_)) {}
ArmModel& ArmModel::operator=(const ArmModel& o) {
  if (this != &o) impl_ = std::make_unique<Impl>(*o.impl_);
  return *this;
}
ArmModel::ArmModel(ArmModel&&) noexcept = default;
ArmModel& ArmModel::operator=(ArmModel&&) noexcept = default;
ArmModel::~ArmModel() = default;

ArmModel::ArmModel(const std::string& path, const std::string& ee_frame, const std::vector<std::string>& locked_joints,
                   bool lock_off_chain)
    : impl_(std::make_unique<Impl>()) {
  if (!std::ifstream(path).good()) fail("path='" + path + "': file not found");
  const std::string suffix = lower_suffix(path);
  pinocchio::Model full;
  try {
    if (suffix == ".urdf")
      pinocchio::urdf::buildModel(path, full);
    else if (suffix == ".xml" || suffix == ".mjcf")
      pinocchio::mjcf::buildModel(path, full);
    else
      fail("path='" + path + "': expected a .urdf or .xml/.mjcf file");
  } catch (const std::invalid_argument&) {
    throw;
  } catch (const std::exception& e) {
    fail("path='" + path + "': cannot be read: " + e.what());
  }
  std::vector<pinocchio::JointIndex> lock;
  for (std::size_t i = 0; i < locked_joints.size(); ++i) {
    const std::string& name = locked_joints[i];
    if (!full.existJointName(name)) {
      std::vector<std::string> names(full.names.begin() + 1, full.names.end());
      fail("locked_joints[" + std::to_string(i) + "]='" + name + "': no such joint (joints: " + joined(names) + ")");
    }
    lock.push_back(full.getJointId(name));
  }
  if (lock_off_chain) {
    // the joints that move ee_frame: the support of its parent joint (root -> ee, in order)
    impl_->model = full;
    const auto fid = impl_->frame_id(ee_frame, "ee_frame");
    const auto& chain = full.supports[full.frames[fid].parentJoint];
    int kept = 0;
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(full.njoints); ++j) {
      const bool on_chain = std::find(chain.begin(), chain.end(), j) != chain.end();
      const bool listed = std::find(lock.begin(), lock.end(), j) != lock.end();
      if (on_chain && !listed && full.nvs[j] > 0) ++kept;
      if (!on_chain && !listed && full.nvs[j] > 0) lock.push_back(j);
    }
    if (kept == 0)
      fail("ee_frame='" + ee_frame + "': no joint moves it (none on the chain from the root to it, or all "
           "locked); lock_off_chain=false (Python: False) keeps the joints of other branches");
    std::sort(lock.begin(), lock.end());
    impl_->model = pinocchio::Model();  // buildReducedModel below writes into an empty model
  }
  if (lock.empty()) {
    impl_->model = full;
  } else {
    const Eigen::VectorXd q0 = pinocchio::neutral(full);
    pinocchio::buildReducedModel(full, lock, q0, impl_->model);
  }
  impl_->init_from_model(ee_frame, "path='" + path + "'");
}

ArmModel ArmModel::external(int dof) {
  if (dof < 1) fail("dof: must be >= 1, got " + std::to_string(dof));
  ArmModel a;
  Impl& m = *a.impl_;
  m.kinematic = false;
  m.n = dof;
  for (int i = 0; i < dof; ++i) m.joint_names.push_back("joint" + std::to_string(i + 1));
  m.armature = m.damping = m.coulomb = Eigen::VectorXd::Zero(dof);
  m.tau_max = Eigen::VectorXd::Constant(dof, std::numeric_limits<double>::infinity());
  m.q_lower = Eigen::VectorXd::Constant(dof, -std::numeric_limits<double>::infinity());
  m.q_upper = Eigen::VectorXd::Constant(dof, std::numeric_limits<double>::infinity());
  m.v_max = Eigen::VectorXd::Constant(dof, kDefaultJointVelocity);
  return a;
}

int ArmModel::dof() const { return impl_->n; }
int ArmModel::nq() const { return impl_->kinematic ? impl_->model.nq : impl_->n; }
bool ArmModel::has_kinematics() const { return impl_->kinematic; }
const std::vector<std::string>& ArmModel::joint_names() const { return impl_->joint_names; }
std::vector<std::string> ArmModel::frame_names() const { return all_frames(impl_->model); }
const std::string& ArmModel::ee_frame() const { return impl_->ee_frame; }

void ArmModel::add_frame(const std::string& name, const std::string& parent_frame, const Eigen::Matrix3d& R,
                         const Eigen::Vector3d& p) {
  auto& m = impl_->model;
  if (!impl_->kinematic) fail("add_frame: the model has no kinematics (ArmModel::external)");
  if (name.empty() || m.existFrame(name)) fail("name='" + name + "': empty or already a frame");
  const auto pid = impl_->frame_id(parent_frame, "parent_frame");
  detail::check_finite("p", p);
  detail::check_finite("R", R);
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 || R.determinant() < 0)
    fail("R: must be a rotation matrix (orthonormal to 1e-6, det +1)");
  // the nearest exact rotation (robots report poses in single precision)
  const Eigen::Matrix3d Rn = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  const auto& parent = m.frames[pid];
  m.addFrame(pinocchio::Frame(name, parent.parentJoint, pid, parent.placement * pinocchio::SE3(Rn, p),
                              pinocchio::OP_FRAME));
}

void ArmModel::set_ee_frame(const std::string& name) {
  if (!impl_->kinematic) fail("set_ee_frame: the model has no kinematics (ArmModel::external)");
  impl_->select_ee(name);
}

Eigen::VectorXd ArmModel::armature() const { return impl_->armature; }
Eigen::VectorXd ArmModel::damping() const { return impl_->damping; }
Eigen::VectorXd ArmModel::coulomb_friction() const { return impl_->coulomb; }
Eigen::VectorXd ArmModel::torque_limits() const { return impl_->tau_max; }

Eigen::VectorXd ArmModel::position_lower() const { return impl_->q_lower; }
Eigen::VectorXd ArmModel::position_upper() const { return impl_->q_upper; }
Eigen::VectorXd ArmModel::velocity_limits() const { return impl_->v_max; }

void ArmModel::set_position_limits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
  detail::check_size("position lower", lower.size(), impl_->n);
  detail::check_size("position upper", upper.size(), impl_->n);
  for (int i = 0; i < impl_->n; ++i)
    if (std::isnan(lower[i]) || std::isnan(upper[i]) || !(lower[i] < upper[i]))
      fail("position limits[" + std::to_string(i) + "]: lower " + detail::num(lower[i]) + " must be < upper " +
           detail::num(upper[i]));
  impl_->q_lower = lower;
  impl_->q_upper = upper;
}

void ArmModel::set_velocity_limits(const Eigen::VectorXd& v) {
  check_vector("velocity_limits", v, impl_->n, true);
  impl_->v_max = v;
}

namespace {
enum class JointVector { kArmature, kDamping, kCoulomb, kTorqueLimits };

// v checked (n entries, ≥ 0; torque limits > 0) into the model's copy and, on a kinematic
// model, into Pinocchio's
void set_joint_vector(ArmModel::Impl& d, JointVector which, const Eigen::VectorXd& v) {
  static const char* const names[] = {"armature", "damping", "coulomb_friction", "torque_limits"};
  check_vector(names[static_cast<int>(which)], v, d.n, which == JointVector::kTorqueLimits);
  switch (which) {
    case JointVector::kArmature: d.armature = v; if (d.kinematic) d.model.armature = v; break;
    case JointVector::kDamping: d.damping = v; if (d.kinematic) d.model.damping = v; break;
    case JointVector::kCoulomb: d.coulomb = v; if (d.kinematic) d.model.friction = v; break;
    case JointVector::kTorqueLimits: d.tau_max = v; if (d.kinematic) d.model.effortLimit = v; break;
  }
}
}  // namespace

void ArmModel::set_armature(const Eigen::VectorXd& v) { set_joint_vector(*impl_, JointVector::kArmature, v); }
void ArmModel::set_damping(const Eigen::VectorXd& v) { set_joint_vector(*impl_, JointVector::kDamping, v); }
void ArmModel::set_coulomb_friction(const Eigen::VectorXd& v) { set_joint_vector(*impl_, JointVector::kCoulomb, v); }
void ArmModel::set_torque_limits(const Eigen::VectorXd& v) { set_joint_vector(*impl_, JointVector::kTorqueLimits, v); }

void ArmModel::remove_payload(double mass, const Eigen::Vector3d& com, const Eigen::Matrix3d& inertia,
                              const std::string& frame) {
  auto& m = impl_->model;
  if (!impl_->kinematic) fail("remove_payload: the model has no kinematics (ArmModel::external)");
  const std::string fname = frame.empty() ? impl_->ee_frame : frame;
  const auto fidx = impl_->frame_id(fname, "frame");
  if (!(mass > 0.0) || !std::isfinite(mass)) fail("mass: must be finite and > 0 [kg], got " + detail::num(mass));
  detail::check_finite("com", com);
  detail::check_spd("inertia", inertia);
  const auto& f = m.frames[fidx];
  const auto& e = m.frames[impl_->ee_id];
  if (f.parentJoint != e.parentJoint)
    fail("frame='" + fname + "': must be rigidly attached to the joint of the ee frame '" + impl_->ee_frame + "'");
  const pinocchio::JointIndex j = f.parentJoint;
  if (j == 0) fail("frame='" + fname + "': is attached to the world, not to a joint");
  const pinocchio::Inertia I_joint = f.placement.act(pinocchio::Inertia(mass, com, pinocchio::Symmetric3(inertia)));
  if (!(I_joint.mass() < m.inertias[j].mass()))
    fail("mass: payload mass " + detail::num(mass) + " >= mass of body '" + m.names[j] + "' " +
         detail::num(m.inertias[j].mass()));
  m.inertias[j] = m.inertias[j] - I_joint;
  set_tool(mass, e.placement.actInv(I_joint.lever()));
}

void ArmModel::set_tool(double mass, const Eigen::Vector3d& com_in_ee) {
  if (!(mass >= 0.0) || !std::isfinite(mass)) fail("mass: must be finite and >= 0 [kg], got " + detail::num(mass));
  detail::check_finite("com_in_ee", com_in_ee);
  impl_->tool_mass = mass;
  impl_->tool_com = com_in_ee;
}
double ArmModel::tool_mass() const { return impl_->tool_mass; }
Eigen::Vector3d ArmModel::tool_com() const { return impl_->tool_com; }
bool ArmModel::payload_removed() const { return impl_->tool_mass > 0.0; }

std::pair<Eigen::Matrix3d, Eigen::Vector3d> ArmModel::frame_placement(const Eigen::VectorXd& q,
                                                                      const std::string& frame) const {
  const auto& m = impl_->model;
  if (!impl_->kinematic) fail("frame_placement: the model has no kinematics (ArmModel::external)");
  detail::check_size("q", q.size(), impl_->n);
  detail::check_finite("q", q);
  const std::string fname = frame.empty() ? impl_->ee_frame : frame;
  const auto fidx = impl_->frame_id(fname, "frame");
  pinocchio::Data d(m);
  Eigen::VectorXd qp(m.nq);
  impl_->configuration(q, qp);
  pinocchio::framesForwardKinematics(m, d, qp);
  const auto& X = d.oMf[fidx];
  return {X.rotation(), X.translation()};
}

}  // namespace mpic
