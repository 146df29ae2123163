// FRI wire codec: the decoder of the LBR monitoring message (robot -> client), its own
// sub-messages (RobotInfo, MonitorData, ConnectionInfo, IpoData) by the schema of version v.
#include "codec_parts.hpp"

namespace mpic {
namespace fri {
namespace {

using namespace detail;

bool dec_robot_info(Reader r, Ctx& c, RobotInfo& ri) noexcept {
  ri.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_i32(r, c, wt, ri.number_of_joints)) return false; ri.has_number_of_joints = true; break;
      case 2: if (!get_i32(r, c, wt, ri.safety_state)) return false; ri.has_safety_state = true; break;
      case 5:
        if (wt != kVarint && wt != kLen) return c.fail(Error::kProtobuf);
        if (!get_repeated_enum(r, c, wt, ri.drive_state, ri.drive_state_count, kJoints)) return false;
        break;
      case 6: if (!get_i32(r, c, wt, ri.operation_mode)) return false; ri.has_operation_mode = true; break;
      case 7: if (!get_i32(r, c, wt, ri.control_mode)) return false; ri.has_control_mode = true; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return true;
}

bool dec_monitor_data(Reader r, Ctx& c, MonitorData& m) noexcept {
  const bool v2 = schema2(c.v);
  m.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    Reader s;
    JointValues* j = nullptr;
    switch (field) {
      case 1: j = &m.measured_joint_position; break;
      case 2: j = &m.measured_torque; break;
      case 3: if (!v2) j = &m.commanded_joint_position; break;
      case 4: j = &m.commanded_torque; break;
      case 5: j = &m.external_torque; break;
      default: break;
    }
    if (j) {
      if (!get_sub(r, c, wt, s) || !dec_joints(s, c, *j)) return false;
      continue;
    }
    if (field == 6 && c.v == Version::k27) {
      if (!get_sub(r, c, wt, s) || !dec_cartesian(s, c, m.external_force)) return false;
    } else if (field == 8) {
      if (!get_sub(r, c, wt, s)) return false;
      if (m.read_io_count >= kMaxIO) return c.fail(Error::kOverflow);
      if (!dec_io(s, c, m.read_io[m.read_io_count++])) return false;
    } else if (field == 9 && v2) {
      if (!get_sub(r, c, wt, s) || !dec_transformation(s, c, m.measured_cartesian_pose)) return false;
    } else if (field == 10 && v2) {
      if (!get_sub(r, c, wt, s) || !dec_redundancy(s, c, m.measured_redundancy_information)) return false;
    } else if (field == 15) {
      if (!get_sub(r, c, wt, s) || !dec_timestamp(s, c, m.timestamp)) return false;
    } else if (!skip(r, c, wt)) {
      return false;
    }
  }
  return true;
}

bool dec_connection_info(Reader r, Ctx& c, ConnectionInfo& ci) noexcept {
  unsigned seen = 0;
  ci.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_i32(r, c, wt, ci.session_state)) return false; seen |= 1; break;
      case 2: if (!get_i32(r, c, wt, ci.quality)) return false; seen |= 2; break;
      case 3: if (!get_u32(r, c, wt, ci.send_period)) return false; ci.has_send_period = true; break;
      case 4: if (!get_u32(r, c, wt, ci.receive_multiplier)) return false; ci.has_receive_multiplier = true; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  if (seen != 3) return c.fail(Error::kMissingRequired);
  if (ci.session_state < IDLE || ci.session_state > COMMANDING_ACTIVE || ci.quality < POOR || ci.quality > EXCELLENT)
    c.fail(Error::kBadEnum);
  return true;
}

bool dec_ipo(Reader r, Ctx& c, IpoData& ipo) noexcept {
  const bool v2 = schema2(c.v);
  ipo.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    Reader s;
    switch (field) {
      case 1: if (!get_sub(r, c, wt, s) || !dec_joints(s, c, ipo.joint_position)) return false; break;
      case 2:
        if (!v2) { if (!skip(r, c, wt)) return false; break; }
        if (!get_sub(r, c, wt, s) || !dec_transformation(s, c, ipo.cartesian_pose)) return false;
        break;
      case 3:
        if (!v2) { if (!skip(r, c, wt)) return false; break; }
        if (!get_sub(r, c, wt, s) || !dec_redundancy(s, c, ipo.redundancy_information)) return false;
        break;
      case 10: if (!get_i32(r, c, wt, ipo.client_command_mode)) return false; ipo.has_client_command_mode = true; break;
      case 11: if (!get_i32(r, c, wt, ipo.overlay_type)) return false; ipo.has_overlay_type = true; break;
      case 12:
        if (!get_double(r, c, wt, ipo.tracking_performance)) return false;
        ipo.has_tracking_performance = true;
        if (!finite(ipo.tracking_performance)) c.fail(Error::kNonFinite);
        break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return true;
}

bool dec_monitoring(Reader r, Ctx& c, MonitoringMessage& m) noexcept {
  bool header = false;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    Reader s;
    switch (field) {
      case 1: if (!get_sub(r, c, wt, s) || !dec_header(s, c, m.header)) return false; header = true; break;
      case 2: if (!get_sub(r, c, wt, s) || !dec_robot_info(s, c, m.robot_info)) return false; break;
      case 3: if (!get_sub(r, c, wt, s) || !dec_monitor_data(s, c, m.monitor_data)) return false; break;
      case 4: if (!get_sub(r, c, wt, s) || !dec_connection_info(s, c, m.connection_info)) return false; break;
      case 5: if (!get_sub(r, c, wt, s) || !dec_ipo(s, c, m.ipo_data)) return false; break;
      case 6:
        if (!get_sub(r, c, wt, s)) return false;
        if (m.requested_transformation_count >= kMaxTransformations) return c.fail(Error::kOverflow);
        if (!dec_transformation(s, c, m.requested_transformations[m.requested_transformation_count++])) return false;
        break;
      case 15:
        if (c.v == Version::k27) { if (!skip(r, c, wt)) return false; break; }
        if (!get_sub(r, c, wt, s) || !dec_end_of(s, c, m.end_of_message_data)) return false;
        break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return header ? true : c.fail(Error::kMissingRequired);
}

}  // namespace

Error decode_monitoring(const std::uint8_t* data, std::size_t n, Version v, MonitoringMessage& out) noexcept {
  return decode_any(data, n, v, out, kMonitorMessageId,
                    [](Reader& r, Ctx& c, MonitoringMessage& m) { dec_monitoring(r, c, m); });
}

}  // namespace fri
}  // namespace mpic
