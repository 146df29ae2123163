// mpic::ArmModel to and from Pinocchio's text archive (own translation unit: the archive
// headers are the slowest part of the build).
#include "arm_model_impl.hpp"

#include "../validate.hpp"

#include <pinocchio/serialization.hpp>

namespace mpic {

ArmModel ArmModel::from_serialized(const std::string& text, const std::string& ee_frame) {
  ArmModel a;
  try {
    a.impl_->model.loadFromString(text);
  } catch (const std::exception& e) {
    detail::fail(std::string("text: not a Pinocchio model archive: ") + e.what());
  }
  a.impl_->init_from_model(ee_frame, "text");
  return a;
}

std::string ArmModel::serialize() const {
  if (!impl_->kinematic) detail::fail("serialize: the model has no kinematics (ArmModel::external)");
  return impl_->model.saveToString();
}

}  // namespace mpic
