// The FRI binding's messages: versions by name, and the two LBR messages as dicts keyed by the
// protocol's field names (camelCase, absent = not present) both ways, for tests and tools.
#include "fri_parts.hpp"

namespace mpic_py {

fri::Version parse_version(const std::string& s) {
  if (s == "1" || s == "1.x" || s == "1.14" || s == "1.15" || s == "1.16") return fri::Version::k1x;
  if (s == "2.5") return fri::Version::k25;
  if (s == "2.7") return fri::Version::k27;
  throw nb::value_error(("version: '" + s + "' (expected '1', '2.5' or '2.7')").c_str());
}
const char* version_name(fri::Version v) {
  return v == fri::Version::k1x ? "1" : (v == fri::Version::k25 ? "2.5" : "2.7");
}

namespace {

// ------------------------------------------------------------------ struct -> dict
nb::list list_of(const double* v, int n) {
  nb::list l;
  for (int i = 0; i < n; ++i) l.append(v[i]);
  return l;
}
nb::dict joints(const fri::JointValues& j) {
  nb::dict d;
  d["value"] = list_of(j.value, fri::kJoints);
  return d;
}
nb::dict stamp(const fri::TimeStamp& t) {
  nb::dict d;
  d["sec"] = t.sec;
  d["nanosec"] = t.nanosec;
  return d;
}
nb::dict cart(const fri::CartesianVector& c) {
  nb::dict d;
  if (c.count) d["element"] = list_of(c.element, c.count);
  return d;
}
nb::dict transf(const fri::Transformation& t, bool v2) {
  nb::dict d;
  d["name"] = std::string(t.name);
  if (t.count) d[v2 ? "element" : "matrix"] = list_of(t.value, t.count);
  if (t.timestamp.has) d["timestamp"] = stamp(t.timestamp);
  return d;
}
nb::dict redund(const fri::RedundancyInformation& r) {
  nb::dict d;
  d["strategy"] = r.strategy;
  d["value"] = r.value;
  return d;
}
nb::dict io(const fri::IOValue& v) {
  nb::dict d;
  d["name"] = std::string(v.name);
  d["type"] = v.type;
  d["direction"] = v.direction;
  if (v.has_digital_value) d["digitalValue"] = v.digital_value;
  if (v.has_analog_value) d["analogValue"] = v.analog_value;
  return d;
}
nb::dict header(const fri::Header& h) {
  nb::dict d;
  d["messageIdentifier"] = h.message_identifier;
  d["sequenceCounter"] = h.sequence_counter;
  d["reflectedSequenceCounter"] = h.reflected_sequence_counter;
  return d;
}
nb::dict end_of(const fri::MessageEndOf& e) {
  nb::dict d;
  if (e.has_message_length) d["messageLength"] = e.message_length;
  if (e.has_checksum) {
    nb::dict c;
    if (e.has_crc32) c["crc32"] = e.crc32;
    d["messageChecksum"] = c;
  }
  return d;
}

}  // namespace

nb::dict monitoring_dict(const fri::MonitoringMessage& m, fri::Version v) {
  const bool v2 = fri::schema2(v);
  nb::dict d;
  d["header"] = header(m.header);
  if (m.robot_info.has) {
    const auto& r = m.robot_info;
    nb::dict x;
    if (r.has_number_of_joints) x["numberOfJoints"] = r.number_of_joints;
    if (r.has_safety_state) x["safetyState"] = r.safety_state;
    if (r.drive_state_count) {
      nb::list l;
      for (int i = 0; i < r.drive_state_count; ++i) l.append(r.drive_state[i]);
      x["driveState"] = l;
    }
    if (r.has_operation_mode) x["operationMode"] = r.operation_mode;
    if (r.has_control_mode) x["controlMode"] = r.control_mode;
    d["robotInfo"] = x;
  }
  if (m.monitor_data.has) {
    const auto& md = m.monitor_data;
    nb::dict x;
    if (md.measured_joint_position.has) x["measuredJointPosition"] = joints(md.measured_joint_position);
    if (md.measured_torque.has) x["measuredTorque"] = joints(md.measured_torque);
    if (md.commanded_joint_position.has) x["commandedJointPosition"] = joints(md.commanded_joint_position);
    if (md.commanded_torque.has) x["commandedTorque"] = joints(md.commanded_torque);
    if (md.external_torque.has) x["externalTorque"] = joints(md.external_torque);
    if (md.external_force.has) x["externalForce"] = cart(md.external_force);
    if (md.read_io_count) {
      nb::list l;
      for (int i = 0; i < md.read_io_count; ++i) l.append(io(md.read_io[i]));
      x["readIORequest"] = l;
    }
    if (md.measured_cartesian_pose.has) x["measuredCartesianPose"] = transf(md.measured_cartesian_pose, v2);
    if (md.measured_redundancy_information.has)
      x["measuredRedundancyInformation"] = redund(md.measured_redundancy_information);
    if (md.timestamp.has) x["timestamp"] = stamp(md.timestamp);
    d["monitorData"] = x;
  }
  if (m.connection_info.has) {
    const auto& c = m.connection_info;
    nb::dict x;
    x["sessionState"] = c.session_state;
    x["quality"] = c.quality;
    if (c.has_send_period) x["sendPeriod"] = c.send_period;
    if (c.has_receive_multiplier) x["receiveMultiplier"] = c.receive_multiplier;
    d["connectionInfo"] = x;
  }
  if (m.ipo_data.has) {
    const auto& p = m.ipo_data;
    nb::dict x;
    if (p.joint_position.has) x["jointPosition"] = joints(p.joint_position);
    if (p.cartesian_pose.has) x["cartesianPose"] = transf(p.cartesian_pose, v2);
    if (p.redundancy_information.has) x["redundancyInformation"] = redund(p.redundancy_information);
    if (p.has_client_command_mode) x["clientCommandMode"] = p.client_command_mode;
    if (p.has_overlay_type) x["overlayType"] = p.overlay_type;
    if (p.has_tracking_performance) x["trackingPerformance"] = p.tracking_performance;
    d["ipoData"] = x;
  }
  if (m.requested_transformation_count) {
    nb::list l;
    for (int i = 0; i < m.requested_transformation_count; ++i) l.append(transf(m.requested_transformations[i], v2));
    d["requestedTransformations"] = l;
  }
  if (m.end_of_message_data.has) d["endOfMessageData"] = end_of(m.end_of_message_data);
  return d;
}

nb::dict command_dict(const fri::CommandMessage& m, fri::Version v) {
  const bool v2 = fri::schema2(v);
  nb::dict d;
  d["header"] = header(m.header);
  if (m.command_data.has) {
    const auto& c = m.command_data;
    nb::dict x;
    if (c.joint_position.has) x["jointPosition"] = joints(c.joint_position);
    if (c.cartesian_wrench_feed_forward.has) x["cartesianWrenchFeedForward"] = cart(c.cartesian_wrench_feed_forward);
    if (c.joint_torque.has) x["jointTorque"] = joints(c.joint_torque);
    if (c.commanded_transformation_count) {
      nb::list l;
      for (int i = 0; i < c.commanded_transformation_count; ++i) l.append(transf(c.commanded_transformations[i], v2));
      x["commandedTransformations"] = l;
    }
    if (c.write_io_count) {
      nb::list l;
      for (int i = 0; i < c.write_io_count; ++i) l.append(io(c.write_io[i]));
      x["writeIORequest"] = l;
    }
    if (c.cartesian_pose.has) x["cartesianPose"] = transf(c.cartesian_pose, v2);
    if (c.redundancy_information.has) x["redundancyInformation"] = redund(c.redundancy_information);
    d["commandData"] = x;
  }
  if (m.end_of_message_data.has) d["endOfMessageData"] = end_of(m.end_of_message_data);
  return d;
}

namespace {

// ------------------------------------------------------------------ dict -> struct (setup-time; throws)
bool has(const nb::dict& d, const char* k) { return d.contains(k); }
nb::dict sub(const nb::dict& d, const char* k) { return nb::cast<nb::dict>(d[k]); }
template <class T>
T num(const nb::dict& d, const char* k) {
  return nb::cast<T>(d[k]);
}
int doubles(nb::handle h, double* out, int cap, const char* what) {
  nb::list l = nb::cast<nb::list>(nb::module_::import_("builtins").attr("list")(h));
  if (static_cast<int>(l.size()) > cap) throw nb::value_error((std::string(what) + ": too many values").c_str());
  int n = 0;
  for (nb::handle x : l) out[n++] = nb::cast<double>(x);
  return n;
}
void set_joints(const nb::dict& d, const char* k, fri::JointValues& j) {
  if (!has(d, k)) return;
  nb::dict x = sub(d, k);
  j.has = true;
  int n = has(x, "value") ? doubles(x["value"], j.value, fri::kJoints, k) : 0;
  if (n != fri::kJoints) throw nb::value_error((std::string(k) + ": expected 7 values").c_str());
}
void set_stamp(const nb::dict& d, const char* k, fri::TimeStamp& t) {
  if (!has(d, k)) return;
  nb::dict x = sub(d, k);
  t.has = true;
  t.sec = num<std::uint32_t>(x, "sec");
  t.nanosec = num<std::uint32_t>(x, "nanosec");
}
void set_cart(const nb::dict& d, const char* k, fri::CartesianVector& c) {
  if (!has(d, k)) return;
  nb::dict x = sub(d, k);
  c.has = true;
  c.count = has(x, "element") ? doubles(x["element"], c.element, 6, k) : 0;
}
void set_name(const nb::dict& x, char* out) {
  std::string s = nb::cast<std::string>(x["name"]);
  if (s.size() > static_cast<std::size_t>(fri::kMaxName)) throw nb::value_error("name: longer than 63 bytes");
  std::memcpy(out, s.data(), s.size());
  out[s.size()] = 0;
}
void set_transf(const nb::dict& x, fri::Transformation& t) {
  t.has = true;
  set_name(x, t.name);
  const char* key = has(x, "element") ? "element" : "matrix";
  t.count = has(x, key) ? doubles(x[key], t.value, 12, key) : 0;
  set_stamp(x, "timestamp", t.timestamp);
}
void set_redund(const nb::dict& d, const char* k, fri::RedundancyInformation& r) {
  if (!has(d, k)) return;
  nb::dict x = sub(d, k);
  r.has = true;
  r.strategy = num<std::int32_t>(x, "strategy");
  r.value = num<double>(x, "value");
}
void set_io(const nb::dict& x, fri::IOValue& v) {
  set_name(x, v.name);
  v.type = num<std::int32_t>(x, "type");
  v.direction = num<std::int32_t>(x, "direction");
  if ((v.has_digital_value = has(x, "digitalValue"))) v.digital_value = num<std::uint64_t>(x, "digitalValue");
  if ((v.has_analog_value = has(x, "analogValue"))) v.analog_value = num<double>(x, "analogValue");
}
void set_header(const nb::dict& d, fri::Header& h) {
  nb::dict x = sub(d, "header");
  h.message_identifier = num<std::uint32_t>(x, "messageIdentifier");
  h.sequence_counter = num<std::uint32_t>(x, "sequenceCounter");
  h.reflected_sequence_counter = num<std::uint32_t>(x, "reflectedSequenceCounter");
}
void set_end_of(const nb::dict& d, fri::MessageEndOf& e) {
  if (!has(d, "endOfMessageData")) return;
  nb::dict x = sub(d, "endOfMessageData");
  e.has = true;
  if ((e.has_message_length = has(x, "messageLength"))) e.message_length = num<std::int32_t>(x, "messageLength");
  if ((e.has_checksum = has(x, "messageChecksum"))) {
    nb::dict c = sub(x, "messageChecksum");
    if ((e.has_crc32 = has(c, "crc32"))) e.crc32 = num<std::int32_t>(c, "crc32");
  }
}
template <class F>
int each(const nb::dict& d, const char* k, int cap, F f) {
  if (!has(d, k)) return 0;
  nb::list l = nb::cast<nb::list>(d[k]);
  if (static_cast<int>(l.size()) > cap) throw nb::value_error((std::string(k) + ": too many entries").c_str());
  int n = 0;
  for (nb::handle h : l) f(nb::cast<nb::dict>(h), n++);
  return n;
}

}  // namespace

fri::MonitoringMessage monitoring_from(const nb::dict& d) {
  fri::MonitoringMessage m;
  set_header(d, m.header);
  if (has(d, "robotInfo")) {
    nb::dict x = sub(d, "robotInfo");
    auto& r = m.robot_info;
    r.has = true;
    if ((r.has_number_of_joints = has(x, "numberOfJoints"))) r.number_of_joints = num<std::int32_t>(x, "numberOfJoints");
    if ((r.has_safety_state = has(x, "safetyState"))) r.safety_state = num<std::int32_t>(x, "safetyState");
    if (has(x, "driveState")) {
      nb::list l = nb::cast<nb::list>(x["driveState"]);
      if (l.size() > 7) throw nb::value_error("driveState: more than 7 values");
      for (nb::handle h : l) r.drive_state[r.drive_state_count++] = nb::cast<std::int32_t>(h);
    }
    if ((r.has_operation_mode = has(x, "operationMode"))) r.operation_mode = num<std::int32_t>(x, "operationMode");
    if ((r.has_control_mode = has(x, "controlMode"))) r.control_mode = num<std::int32_t>(x, "controlMode");
  }
  if (has(d, "monitorData")) {
    nb::dict x = sub(d, "monitorData");
    auto& md = m.monitor_data;
    md.has = true;
    set_joints(x, "measuredJointPosition", md.measured_joint_position);
    set_joints(x, "measuredTorque", md.measured_torque);
    set_joints(x, "commandedJointPosition", md.commanded_joint_position);
    set_joints(x, "commandedTorque", md.commanded_torque);
    set_joints(x, "externalTorque", md.external_torque);
    set_cart(x, "externalForce", md.external_force);
    md.read_io_count = each(x, "readIORequest", fri::kMaxIO, [&](const nb::dict& e, int i) { set_io(e, md.read_io[i]); });
    if (has(x, "measuredCartesianPose")) set_transf(sub(x, "measuredCartesianPose"), md.measured_cartesian_pose);
    set_redund(x, "measuredRedundancyInformation", md.measured_redundancy_information);
    set_stamp(x, "timestamp", md.timestamp);
  }
  if (has(d, "connectionInfo")) {
    nb::dict x = sub(d, "connectionInfo");
    auto& c = m.connection_info;
    c.has = true;
    c.session_state = num<std::int32_t>(x, "sessionState");
    c.quality = num<std::int32_t>(x, "quality");
    if ((c.has_send_period = has(x, "sendPeriod"))) c.send_period = num<std::uint32_t>(x, "sendPeriod");
    if ((c.has_receive_multiplier = has(x, "receiveMultiplier"))) c.receive_multiplier = num<std::uint32_t>(x, "receiveMultiplier");
  }
  if (has(d, "ipoData")) {
    nb::dict x = sub(d, "ipoData");
    auto& p = m.ipo_data;
    p.has = true;
    set_joints(x, "jointPosition", p.joint_position);
    if (has(x, "cartesianPose")) set_transf(sub(x, "cartesianPose"), p.cartesian_pose);
    set_redund(x, "redundancyInformation", p.redundancy_information);
    if ((p.has_client_command_mode = has(x, "clientCommandMode"))) p.client_command_mode = num<std::int32_t>(x, "clientCommandMode");
    if ((p.has_overlay_type = has(x, "overlayType"))) p.overlay_type = num<std::int32_t>(x, "overlayType");
    if ((p.has_tracking_performance = has(x, "trackingPerformance"))) p.tracking_performance = num<double>(x, "trackingPerformance");
  }
  m.requested_transformation_count = each(d, "requestedTransformations", fri::kMaxTransformations,
                                          [&](const nb::dict& e, int i) { set_transf(e, m.requested_transformations[i]); });
  set_end_of(d, m.end_of_message_data);
  return m;
}

fri::CommandMessage command_from(const nb::dict& d) {
  fri::CommandMessage m;
  set_header(d, m.header);
  if (has(d, "commandData")) {
    nb::dict x = sub(d, "commandData");
    auto& c = m.command_data;
    c.has = true;
    set_joints(x, "jointPosition", c.joint_position);
    set_cart(x, "cartesianWrenchFeedForward", c.cartesian_wrench_feed_forward);
    set_joints(x, "jointTorque", c.joint_torque);
    c.commanded_transformation_count = each(x, "commandedTransformations", fri::kMaxTransformations,
                                            [&](const nb::dict& e, int i) { set_transf(e, c.commanded_transformations[i]); });
    c.write_io_count = each(x, "writeIORequest", fri::kMaxIO, [&](const nb::dict& e, int i) { set_io(e, c.write_io[i]); });
    if (has(x, "cartesianPose")) set_transf(sub(x, "cartesianPose"), c.cartesian_pose);
    set_redund(x, "redundancyInformation", c.redundancy_information);
  }
  set_end_of(d, m.end_of_message_data);
  return m;
}

View view(nb::handle h) {
  if (nb::isinstance<nb::bytes>(h)) {
    nb::bytes b = nb::borrow<nb::bytes>(h);
    return {reinterpret_cast<const std::uint8_t*>(b.c_str()), b.size()};
  }
  if (PyByteArray_Check(h.ptr()))
    return {reinterpret_cast<const std::uint8_t*>(PyByteArray_AS_STRING(h.ptr())),
            static_cast<std::size_t>(PyByteArray_GET_SIZE(h.ptr()))};
  throw nb::type_error("data: expected bytes or bytearray");
}

}  // namespace mpic_py
