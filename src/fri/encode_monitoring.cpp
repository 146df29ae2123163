// FRI wire codec: the encoder of the LBR monitoring message (robot -> client; the robot stand-in
// of the tests and the simulator speaks it); only the fields of version v's schema are written.
#include "codec_parts.hpp"

namespace mpic {
namespace fri {

using namespace detail;

std::size_t encode_monitoring(const MonitoringMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept {
  const bool v2 = schema2(v);
  return encode_message(v, m.end_of_message_data, out, cap, [&](Writer& w) {
    const int cap_t = v2 ? 7 : 12;
    put_header(w, m.header);
    const RobotInfo& ri = m.robot_info;
    if (ri.has) {
      auto* s = w.begin(2);
      if (ri.has_number_of_joints) w.i32(1, ri.number_of_joints);
      if (ri.has_safety_state) w.i32(2, ri.safety_state);
      if (ri.drive_state_count > 0) {  // packed, as nanopb writes a static array
        if (ri.drive_state_count > kJoints) w.ok = false;
        std::size_t len = 0;
        for (int i = 0; i < ri.drive_state_count && i < kJoints; ++i) {
          std::uint64_t x = static_cast<std::uint64_t>(static_cast<std::int64_t>(ri.drive_state[i]));
          do { ++len; x >>= 7; } while (x);
        }
        w.tag(5, kLen);
        w.varint(len);
        for (int i = 0; i < ri.drive_state_count && i < kJoints; ++i)
          w.varint(static_cast<std::uint64_t>(static_cast<std::int64_t>(ri.drive_state[i])));
      }
      if (ri.has_operation_mode) w.i32(6, ri.operation_mode);
      if (ri.has_control_mode) w.i32(7, ri.control_mode);
      w.finish(s);
    }
    const MonitorData& md = m.monitor_data;
    if (md.has) {
      auto* s = w.begin(3);
      put_joints(w, 1, md.measured_joint_position);
      put_joints(w, 2, md.measured_torque);
      if (!v2) put_joints(w, 3, md.commanded_joint_position);
      put_joints(w, 4, md.commanded_torque);
      put_joints(w, 5, md.external_torque);
      if (v == Version::k27) put_cartesian(w, 6, md.external_force);
      if (md.read_io_count > kMaxIO) w.ok = false;
      for (int i = 0; i < md.read_io_count && i < kMaxIO; ++i) put_io(w, 8, md.read_io[i]);
      if (v2) {
        if (md.measured_cartesian_pose.has) put_transformation(w, 9, md.measured_cartesian_pose, 7);
        put_redundancy(w, 10, md.measured_redundancy_information);
      }
      put_timestamp(w, 15, md.timestamp);
      w.finish(s);
    }
    const ConnectionInfo& ci = m.connection_info;
    if (ci.has) {
      auto* s = w.begin(4);
      w.i32(1, ci.session_state);
      w.i32(2, ci.quality);
      if (ci.has_send_period) w.u32(3, ci.send_period);
      if (ci.has_receive_multiplier) w.u32(4, ci.receive_multiplier);
      w.finish(s);
    }
    const IpoData& ipo = m.ipo_data;
    if (ipo.has) {
      auto* s = w.begin(5);
      put_joints(w, 1, ipo.joint_position);
      if (v2) {
        if (ipo.cartesian_pose.has) put_transformation(w, 2, ipo.cartesian_pose, 7);
        put_redundancy(w, 3, ipo.redundancy_information);
      }
      if (ipo.has_client_command_mode) w.i32(10, ipo.client_command_mode);
      if (ipo.has_overlay_type) w.i32(11, ipo.overlay_type);
      if (ipo.has_tracking_performance) w.dbl(12, ipo.tracking_performance);
      w.finish(s);
    }
    if (m.requested_transformation_count > kMaxTransformations) w.ok = false;
    for (int i = 0; i < m.requested_transformation_count && i < kMaxTransformations; ++i)
      put_transformation(w, 6, m.requested_transformations[i], cap_t);
  });
}

}  // namespace fri
}  // namespace mpic
