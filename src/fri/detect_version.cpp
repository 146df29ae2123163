// FRI wire codec: the protocol version a robot's monitoring datagram shows (codec.hpp).
#include "mpic/fri/codec.hpp"

namespace mpic {
namespace fri {

bool detect_version(const std::uint8_t* data, std::size_t n, MonitoringMessage& scratch, Version& v,
                    bool& sure) noexcept {
  if (decode_monitoring(data, n, Version::k27, scratch) == Error::kOk) {
    v = Version::k27;
    sure = true;
    return true;
  }
  // unframed: 2.x schema first (it reads the 2.x-only fields); 1.x when field 3 is present
  Error e2 = decode_monitoring(data, n, Version::k25, scratch);
  const bool v2_fields = scratch.monitor_data.measured_cartesian_pose.has ||
                         scratch.monitor_data.measured_redundancy_information.has ||
                         scratch.ipo_data.cartesian_pose.has || scratch.ipo_data.redundancy_information.has;
  Error e1 = decode_monitoring(data, n, Version::k1x, scratch);
  bool v1_fields = scratch.monitor_data.commanded_joint_position.has;
  // a transformation of more than 7 values is a 1.x matrix (2.x quaternion transformations hold 7)
  for (int i = 0; i < scratch.requested_transformation_count; ++i)
    if (scratch.requested_transformations[i].count > 7) v1_fields = true;
  if (e1 == Error::kOk && v1_fields && !v2_fields) {
    v = Version::k1x;
    sure = true;
    return true;
  }
  if (e2 == Error::kOk) {
    v = Version::k25;
    sure = v2_fields && !v1_fields;
    return true;
  }
  if (e1 == Error::kOk) {
    v = Version::k1x;
    sure = false;
    return true;
  }
  return false;
}

}  // namespace fri
}  // namespace mpic
