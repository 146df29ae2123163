// Python binding of the FRI wire codec and client session (src/fri): mpic._core.fri.
// Messages cross as dicts keyed by the protocol's field names (camelCase, absent = not present),
// for tests and tools; the per-tick path (FriClient.receive / answer) passes bytes and arrays.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <mpic/fri/client.hpp>
#include <mpic/fri/codec.hpp>
#include <mpic/fri/link.hpp>
#ifdef MPIC_WITH_ARM
#include <mpic/fri/driver_tick.hpp>
#endif

#include <arpa/inet.h>
#include <alloca.h>
#include <malloc.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <cerrno>
#include <memory>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iterator>
#include <string>

#include "common.hpp"
#ifdef MPIC_WITH_ARM
#include "py_arm.hpp"
#endif

namespace mpic_py {
namespace {

namespace fri = mpic::fri;
using Bytes = nb::bytes;

fri::Version parse_version(const std::string& s) {
  if (s == "1" || s == "1.x" || s == "1.14" || s == "1.15" || s == "1.16") return fri::Version::k1x;
  if (s == "2.5") return fri::Version::k25;
  if (s == "2.7") return fri::Version::k27;
  throw nb::value_error(("version: '" + s + "' (expected '1', '2.5' or '2.7')").c_str());
}
const char* version_name(fri::Version v) {
  return v == fri::Version::k1x ? "1" : (v == fri::Version::k25 ? "2.5" : "2.7");
}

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

struct View {
  const std::uint8_t* p;
  std::size_t n;
};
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

using Vec7 = nb::ndarray<nb::numpy, const double, nb::shape<7>>;
using In7 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
nb::object arr7(const double* v, nb::handle owner) {
  size_t shape[1] = {7};
  return nb::cast(Vec7(v, 1, shape, owner));
}

struct PyClient {
  fri::Client c;
  std::uint8_t buf[fri::kMaxDatagram];
  double tau_sent[7] = {0, 0, 0, 0, 0, 0, 0};  // the last torques active_step sent (rate limit)
  PyClient(fri::VersionMode m, fri::PositionCommand p) : c(m, p) {}
};

using Rows = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// (H, 6) reference rows into m; false (m untouched) for another shape
bool copy_rows(nb::handle h, mpic::RowMatrixXd& m) {
  Rows r;
  if (!nb::try_cast(h, r, false) || r.shape(0) != static_cast<size_t>(m.rows()) || r.shape(1) != 6) return false;
  std::memcpy(m.data(), r.data(), sizeof(double) * 6 * m.rows());
  return true;
}


std::uint32_t parse_ip(const std::string& s, const char* what) {
  in_addr a{};
  if (inet_pton(AF_INET, s.c_str(), &a) != 1)
    throw nb::value_error((std::string(what) + "=" + s + ": not an IPv4 address").c_str());
  return ntohl(a.s_addr);
}
std::string ip_text(std::uint32_t ip) {
  in_addr a{};
  a.s_addr = htonl(ip);
  char b[INET_ADDRSTRLEN] = {0};
  inet_ntop(AF_INET, &a, b, sizeof b);
  return b;
}

// The UDP link and (with the arm controller) the C++ tick. Python keeps the client and the arm
// controller alive through the references held here.
struct PyLink {
  fri::Link link;
  nb::object client_obj;
  PyClient* client;
  double rec[64] = {0};
#ifdef MPIC_WITH_ARM
  static_assert(fri::rec::kSize == 64, "record size");
  std::unique_ptr<fri::DriverTick> tick;
  nb::object arm_obj, P, V, A;
  fri::TickStatus status;
  // per-tick profile of stepped ticks (a benchmark's; off by default): rows of kProfileCols
  static constexpr int kProfileCols = 10;
  std::unique_ptr<double[]> prof;
  long prof_cap = 0, prof_n = 0;
#endif
  PyLink(nb::object c) : client_obj(std::move(c)), client(nb::cast<PyClient*>(client_obj)) {
#ifdef MPIC_WITH_ARM
    tick.reset(new fri::DriverTick(link, client->c));
#endif
  }
};
}  // namespace

void bind_fri(nb::module_& mod) {
  nb::module_ m = mod.def_submodule("fri", "KUKA FRI wire codec and client session (C++, no allocation per tick)");
  m.attr("MONITOR_MESSAGE_ID") = fri::kMonitorMessageId;
  m.attr("COMMAND_MESSAGE_ID") = fri::kCommandMessageId;
  m.attr("MAX_DATAGRAM") = fri::kMaxDatagram;
  m.attr("SESSION_STATES") = nb::make_tuple("IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT",
                                            "COMMANDING_ACTIVE");
  m.attr("QUALITIES") = nb::make_tuple("POOR", "FAIR", "GOOD", "EXCELLENT");
  nb::list errs;
  for (int i = 0; i < fri::kErrorCount; ++i) errs.append(fri::to_string(static_cast<fri::Error>(i)));
  m.attr("ERRORS") = nb::tuple(errs);
  m.def(
      "lock_memory",
      [](long stack_bytes) {
        // real-time memory setup (as a robot loop does it): no heap trimming, no mmap'ed
        // allocations (freed memory stays mapped), every page of the process locked in RAM now
        // and later (no page faults in the loop), and `stack_bytes` of this thread's stack
        // touched so that its pages are mapped (and so locked) before the loop
        if (stack_bytes < 0 || stack_bytes > (64L << 20)) throw nb::value_error("stack_bytes: 0 .. 64 MiB");
        mallopt(M_TRIM_THRESHOLD, -1);
        mallopt(M_MMAP_MAX, 0);
        std::string err;
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) err = std::strerror(errno);
        if (stack_bytes > 0) {
          volatile unsigned char* p = static_cast<volatile unsigned char*>(alloca(static_cast<std::size_t>(stack_bytes)));
          for (long i = 0; i < stack_bytes; i += 4096) p[i] = 0;
          p[stack_bytes - 1] = 0;
        }
        return err;
      },
      "stack_bytes"_a = 512 * 1024,
      "mlockall(MCL_CURRENT | MCL_FUTURE), no heap trimming / mmap'ed allocations (mallopt), and the "
      "stack prefaulted: '' when done, else why mlockall was refused (e.g. RLIMIT_MEMLOCK).");
  m.def("unlock_memory", []() {
    munlockall();
    mallopt(M_TRIM_THRESHOLD, 128 * 1024);
    mallopt(M_MMAP_MAX, 65536);
  }, "Undo lock_memory (glibc's default thresholds).");
  m.def("crc32", [](nb::handle data) { View v = view(data); return fri::crc32(v.p, v.n); }, "data"_a,
        "Standard reflected CRC-32 (zlib.crc32).");
  m.def("encode_monitoring",
        [](const nb::dict& d, const std::string& version) {
          fri::MonitoringMessage msg = monitoring_from(d);
          std::uint8_t out[fri::kMaxDatagram];
          std::size_t n = fri::encode_monitoring(msg, parse_version(version), out, sizeof out);
          if (!n) throw nb::value_error("encode_monitoring: does not fit in 1500 bytes or a field is beyond its cap");
          return nb::bytes(reinterpret_cast<const char*>(out), n);
        },
        "message"_a, "version"_a, "A monitoring message (dict of the protocol's field names) as one datagram.");
  m.def("encode_command",
        [](const nb::dict& d, const std::string& version) {
          fri::CommandMessage msg = command_from(d);
          std::uint8_t out[fri::kMaxDatagram];
          std::size_t n = fri::encode_command(msg, parse_version(version), out, sizeof out);
          if (!n) throw nb::value_error("encode_command: does not fit in 1500 bytes or a field is beyond its cap");
          return nb::bytes(reinterpret_cast<const char*>(out), n);
        },
        "message"_a, "version"_a, "A command message (dict) as one datagram.");
  m.def("decode_monitoring",
        [](nb::handle data, const std::string& version) {
          View v = view(data);
          fri::Version ver = parse_version(version);
          auto* msg = new fri::MonitoringMessage;
          fri::Error e = fri::decode_monitoring(v.p, v.n, ver, *msg);
          nb::dict d = monitoring_dict(*msg, ver);
          delete msg;
          return nb::make_tuple(fri::to_string(e), d);
        },
        "data"_a, "version"_a, "(error text, 'ok' when valid; dict of what was read).");
  m.def("decode_command",
        [](nb::handle data, const std::string& version) {
          View v = view(data);
          fri::Version ver = parse_version(version);
          auto* msg = new fri::CommandMessage;
          fri::Error e = fri::decode_command(v.p, v.n, ver, *msg);
          nb::dict d = command_dict(*msg, ver);
          delete msg;
          return nb::make_tuple(fri::to_string(e), d);
        },
        "data"_a, "version"_a, "(error text; dict of what was read).");
  m.def("detect_version",
        [](nb::handle data) -> nb::object {
          View v = view(data);
          auto* scratch = new fri::MonitoringMessage;
          fri::Version ver;
          bool sure = false;
          bool ok = fri::detect_version(v.p, v.n, *scratch, ver, sure);
          delete scratch;
          if (!ok) return nb::none();
          return nb::make_tuple(version_name(ver), sure);
        },
        "data"_a, "(version, sure) a robot datagram shows, or None.");
  m.def("fuzz_decode",
        [](nb::handle data, const std::string& version) {
          // decode one datagram both ways without building Python objects (the fuzz test):
          // (monitoring error, command error, all doubles read finite or error reported)
          View v = view(data);
          fri::Version ver = parse_version(version);
          static fri::MonitoringMessage mm;
          static fri::CommandMessage cm;
          fri::Error a, b;
          {
            nb::gil_scoped_release nogil;
            a = fri::decode_monitoring(v.p, v.n, ver, mm);
            b = fri::decode_command(v.p, v.n, ver, cm);
          }
          return nb::make_tuple(fri::to_string(a), fri::to_string(b));
        },
        "data"_a, "version"_a);

#ifdef MPIC_WITH_ARM
  m.def(
      "wrench_from_joint_torque",
      [](PyArmController& c, In7 tau_ext, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> out) {
        // f = -(J J^T + 1e-9 I)^-1 J tau_ext with J of the controller's last step: the damped
        // (J^T)^+ of a joint torque from the environment; no allocation (fixed-size Eigen)
        if (tau_ext.shape(0) != 7 || out.shape(0) != 6 || c.ctrl.dof() != 7)
          throw nb::value_error("wrench_from_joint_torque: tau_ext (7,), out (6,), a 7-joint controller");
        const mpic::Matrix6Xd& J = c.ctrl.dynamics().J;
        Eigen::Map<const Eigen::Matrix<double, 7, 1>> t(tau_ext.data());
        Eigen::Map<Eigen::Matrix<double, 6, 1>> f(out.data());
        bool finite = true;
        for (int i = 0; i < 7; ++i) finite = finite && std::isfinite(t[i]);
        if (J.cols() != 7 || !finite || !J.allFinite()) {
          f.setZero();
          return false;
        }
        Eigen::Matrix<double, 6, 6> A = J * J.transpose();
        A.diagonal().array() += 1e-9;
        Eigen::Matrix<double, 6, 1> b = J * t;
        f = -A.ldlt().solve(b);
        if (!f.allFinite()) f.setZero();
        return true;
      },
      "arm_controller"_a, "tau_ext"_a, "out"_a,
      "The FRI fallback wrench: out = -(J^T)^+ tau_ext (the wrench the ee exerts on the environment when "
      "tau_ext = J^T F is the environment's torque on the joints), J of the arm controller's last step. "
      "False (out = 0) for non-finite input or no step yet. No allocation.");
  m.def(
      "active_step",
      [](PyClient& c, PyArmController& a, double t, nb::handle p_ref, nb::handle v_ref, nb::handle a_ref,
         bool brake, nb::handle wrench, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> f_out) {
        // One COMMANDING_ACTIVE tick in C++ after FriClient.receive: the measured q, the wrench
        // (None: -(J^T)^+ externalTorque with J of the last step; else the 6 values given), the
        // ArmController step (q' estimated by the controller's filter), the answer with its
        // torques. Returns (datagram, ArmOutput); f_out receives the wrench used.
        if (c.c.session_state() != fri::COMMANDING_ACTIVE || !c.c.answer_due() || a.ctrl.dof() != 7 ||
            f_out.shape(0) != 6)
          throw nb::value_error("active_step: needs an answer due in COMMANDING_ACTIVE, a 7-joint controller, f_out (6,)");
        mpic::ArmInput& in = a.in;
        in.t = t;
        std::memcpy(in.q.data(), c.c.measured_position(), sizeof(double) * 7);
        in.dq.setZero();
        Eigen::Map<Eigen::Matrix<double, 6, 1>> f(f_out.data());
        bool ok = true;
        if (wrench.is_none()) {
          const mpic::Matrix6Xd& J = a.ctrl.dynamics().J;
          Eigen::Map<const Eigen::Matrix<double, 7, 1>> te(c.c.external_torque());
          if (J.cols() == 7 && J.allFinite()) {
            Eigen::Matrix<double, 6, 6> M = J * J.transpose();
            M.diagonal().array() += 1e-9;
            f = -M.ldlt().solve(J * te);
            if (!f.allFinite()) f.setZero();
          } else {
            f.setZero();
          }
        } else {
          In7 w;
          ok = nb::try_cast(wrench, w, false) && w.shape(0) == 6;
          if (ok) std::memcpy(f.data(), w.data(), sizeof(double) * 6); else f.setZero();
        }
        in.wrench = f;
        in.use_wrench_ff = false;
        ok = copy_rows(p_ref, in.p_ref) && copy_rows(v_ref, in.v_ref) && copy_rows(a_ref, in.a_ref) && ok;
        in.use_tau_last = true;
        std::memcpy(in.tau_last.data(), c.tau_sent, sizeof c.tau_sent);
        in.use_dynamics = false;
        in.use_u_command = false;
        in.brake = brake;
        in.malformed = !ok;
        a.ctrl.step(in, a.out);
        std::size_t n = c.c.answer(a.out.tau.data(), nullptr, c.buf, sizeof c.buf);
        std::memcpy(c.tau_sent, a.out.tau.data(), sizeof c.tau_sent);
        return nb::make_tuple(nb::bytes(reinterpret_cast<const char*>(c.buf), n), a.out);
      },
      "client"_a, "arm_controller"_a, "t"_a, "p_ref"_a, "v_ref"_a, "a_ref"_a, "brake"_a, "wrench"_a.none(),
      "f_out"_a);
#endif

  nb::class_<PyClient>(m, "FriClient",
                       "The client session: receive(datagram) -> 'ok' or the error; answer(tau, q) -> the "
                       "datagram to send (b'' when none is due).")
      .def(
          "__init__",
          [](PyClient* self, const std::string& version, const std::string& position) {
            fri::VersionMode vm = fri::VersionMode::kAuto;
            if (version != "auto") vm = static_cast<fri::VersionMode>(static_cast<std::uint8_t>(parse_version(version)));
            fri::PositionCommand pc;
            if (position == "ipo") pc = fri::PositionCommand::kIpo;
            else if (position == "measured") pc = fri::PositionCommand::kMeasured;
            else throw nb::value_error(("position: '" + position + "' (expected 'ipo' or 'measured')").c_str());
            new (self) PyClient(vm, pc);
          },
          "version"_a = "auto", "position"_a = "ipo")
      .def("reset", [](PyClient& s) {
        s.c.reset();
        std::fill(std::begin(s.tau_sent), std::end(s.tau_sent), 0.0);
      })
      .def("receive",
           [](PyClient& s, nb::handle data) {
             View v = view(data);
             return fri::to_string(s.c.receive(v.p, v.n));
           },
           "data"_a)
      .def("answer",
           [](PyClient& s, nb::handle tau, nb::handle q) {
             const double* t = nullptr;
             const double* qq = nullptr;
             In7 ta, qa;
             if (!tau.is_none()) {
               ta = nb::cast<In7>(tau);
               if (ta.shape(0) != 7) throw nb::value_error("tau: expected 7 values");
               t = ta.data();
             }
             if (!q.is_none()) {
               qa = nb::cast<In7>(q);
               if (qa.shape(0) != 7) throw nb::value_error("q: expected 7 values");
               qq = qa.data();
             }
             std::size_t n = s.c.answer(t, qq, s.buf, sizeof s.buf);
             return nb::bytes(reinterpret_cast<const char*>(s.buf), n);
           },
           "tau"_a.none() = nb::none(), "q"_a.none() = nb::none())
      .def_prop_ro("answer_due", [](const PyClient& s) { return s.c.answer_due(); })
      .def_prop_ro("session_state", [](const PyClient& s) { return s.c.session_state(); })
      .def_prop_ro("previous_state", [](const PyClient& s) { return s.c.previous_state(); })
      .def_prop_ro("state_changed", [](const PyClient& s) { return s.c.state_changed(); })
      .def_prop_ro("quality", [](const PyClient& s) { return s.c.quality(); })
      .def_prop_ro("version", [](const PyClient& s) -> nb::object {
        if (!s.c.version_known()) return nb::none();
        return nb::str(version_name(s.c.version()));
      })
      .def_prop_ro("version_sure", [](const PyClient& s) { return s.c.version_sure(); })
      .def_prop_ro("sequence_counter", [](const PyClient& s) { return s.c.sequence_counter(); })
      .def_prop_ro("robot_sequence_counter", [](const PyClient& s) { return s.c.robot_sequence_counter(); })
      .def_prop_ro("sample_time", [](const PyClient& s) { return s.c.sample_time(); })
      .def_prop_ro("receive_multiplier", [](const PyClient& s) { return s.c.receive_multiplier(); })
      .def_prop_ro("torque_mode", [](const PyClient& s) { return s.c.torque_mode(); })
      .def_prop_ro("last_error", [](const PyClient& s) { return fri::to_string(s.c.last_error()); })
      .def_prop_ro("has_measured_position", [](const PyClient& s) { return s.c.has_measured_position(); })
      .def_prop_ro("has_external_torque", [](const PyClient& s) { return s.c.has_external_torque(); })
      .def_prop_ro("measured_position", [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.measured_position(), self); },
                   "7 measured joint angles [rad] (a read-only view, updated in place)")
      .def_prop_ro("ipo_position", [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.ipo_position(), self); })
      .def_prop_ro("external_torque", [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.external_torque(), self); })
      .def_prop_ro("measured_torque", [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.measured_torque(), self); })
      .def_prop_ro("message", [](const PyClient& s) { return monitoring_dict(s.c.message(), s.c.version()); },
                   "the last accepted monitoring message as a dict (allocates: not for the loop)")
      .def_prop_ro("counters", [](const PyClient& s) {
        const auto& k = s.c.counters();
        nb::dict d;
        d["received"] = k.received;
        d["accepted"] = k.accepted;
        d["malformed"] = k.malformed;
        d["answered"] = k.answered;
        d["skipped"] = k.skipped;
        d["state_changes"] = k.state_changes;
        d["missing_ipo"] = k.missing_ipo;
        d["mode_mismatch"] = k.mode_mismatch;
        d["replaced"] = k.torque_replaced;
        d["malformed_in_a_row"] = k.malformed_in_a_row;
        nb::dict e;
        for (int i = 1; i < fri::kErrorCount; ++i)
          if (k.by_error[i]) e[fri::to_string(static_cast<fri::Error>(i))] = k.by_error[i];
        d["errors"] = e;
        return d;
      });

  nb::class_<PyLink>(m, "FriLink",
                     "The FRI UDP link in C++: a socket opened and bound at setup, one robot datagram per "
                     "tick() with a bounded wait, the robot's address locked, foreign datagrams dropped "
                     "and counted; with the arm controller (configure) the whole COMMANDING_ACTIVE tick "
                     "(receive -> decode -> step -> encode -> send) in one call, no allocation.")
      .def(
          "__init__",
          [](PyLink* self, nb::object client, const std::string& bind, int port) {
            if (port < 0 || port > 65535) throw nb::value_error("port: expected 0..65535");
            std::uint32_t ip = parse_ip(bind, "bind");
            if (!nb::isinstance<PyClient>(client)) throw nb::type_error("client: expected a FriClient");
            new (self) PyLink(client);
            int e = self->link.open(ip, static_cast<std::uint16_t>(port));
            if (e) {
              self->~PyLink();
              throw std::runtime_error("cannot bind UDP " + bind + ":" + std::to_string(port) + ": " +
                                       std::strerror(e));
            }
          },
          "client"_a, "bind"_a, "port"_a)
      .def("close", [](PyLink& s) { s.link.close(); })
      .def("set_host", [](PyLink& s, const std::string& ip) { s.link.set_host(parse_ip(ip, "host")); }, "ip"_a,
           "Receive only this IPv4 address (any port) until lock_peer().")
      .def("lock_peer",
           [](PyLink& s, const std::string& ip, int port) {
             s.link.lock_peer(fri::Endpoint{parse_ip(ip, "peer"), static_cast<std::uint16_t>(port)});
           },
           "ip"_a, "port"_a, "From now on receive only this source and answer it.")
      .def_prop_ro("peer", [](const PyLink& s) -> nb::object {
        if (!s.link.locked()) return nb::none();
        return nb::make_tuple(ip_text(s.link.peer().ip), s.link.peer().port);
      })
      .def_prop_ro("last_source", [](const PyLink& s) {
        return nb::make_tuple(ip_text(s.link.last_source().ip), s.link.last_source().port);
      })
      .def_prop_ro("local_port", [](const PyLink& s) {
        sockaddr_in a{};
        socklen_t n = sizeof a;
        if (s.link.fd() < 0 || getsockname(s.link.fd(), reinterpret_cast<sockaddr*>(&a), &n) != 0) return 0;
        return static_cast<int>(ntohs(a.sin_port));
      })
      .def("receive",
           [](PyLink& s, double timeout) -> nb::object {
             // setup / non-commanding path: one datagram given to the client; None on timeout
             long n;
             std::uint8_t big[2048];
             {
               nb::gil_scoped_release nogil;
               n = s.link.receive(timeout, big, sizeof big);
             }
             if (n < 0) return nb::none();
             return nb::str(fri::to_string(s.client->c.receive(big, static_cast<std::size_t>(n))));
           },
           "timeout"_a, "The next datagram from the robot (bounded wait [s]) given to the client: 'ok', the "
           "error text of a malformed one, or None on timeout.")
      .def("send",
           [](PyLink& s, nb::handle data) {
             View v = view(data);
             return v.n ? s.link.send(v.p, v.n) : false;
           },
           "data"_a, "Send to the locked robot; False (counted) on error.")
      .def("set_busy_poll",
           [](PyLink& s, double spin, double period) {
             if (!(spin >= 0) || !(period >= 0) || (spin > 0 && spin > period))
               throw nb::value_error("set_busy_poll: spin must be >= 0 and at most the period [s]");
             s.link.set_busy_poll(spin, period);
           },
           "spin"_a, "period"_a,
           "Busy-poll receive: spin [s] on the socket around the next datagram's due time (the last one's "
           "arrival + period [s]) instead of sleeping; 0: off.")
      .def_prop_ro("spin_hits", [](const PyLink& s) { return s.link.spin_hits(); },
                   "datagrams caught by the busy-poll spin")
      .def_prop_ro("busy_poll", [](const PyLink& s) { return s.link.busy_poll(); }, "the busy-poll spin [s] (0: off)")
      .def("set_warm_up",
           [](PyLink& s, double lead) {
             if (!(lead >= 0) || !(lead < 1.0)) throw nb::value_error("set_warm_up: lead must be in [0, 1) [s]");
             s.tick->set_warm_up(lead);
           },
           "lead"_a, "Warm-up: lead [s] before the next datagram's due time at which tick() runs the tick's work "
           "once on the last datagram into scratch outputs (nothing sent, no state changed); 0: off.")
      .def_prop_ro("warm_ups", [](const PyLink& s) { return s.tick->warm_ups(); }, "warm-ups run")
      .def_prop_ro("t_rx", [](const PyLink& s) { return s.link.t_rx(); },
                   "when the last datagram was there [s, time.perf_counter's clock]")
      .def_prop_ro("counters", [](const PyLink& s) {
        const auto& k = s.link.counters();
        nb::dict d;
        d["received"] = k.received;
        d["foreign"] = k.foreign;
        d["sent"] = k.sent;
        d["send_errors"] = k.send_errors;
        d["recv_errors"] = k.recv_errors;
        d["last_send_error"] = k.last_send_errno ? std::string(std::strerror(k.last_send_errno)) : std::string();
        return d;
      })
      .def_prop_ro("foreign_sources", [](const PyLink& s) {
        nb::list l;
        for (int i = 0; i < s.link.foreign_source_count(); ++i)
          l.append(ip_text(s.link.foreign_source(i).ip) + ":" + std::to_string(s.link.foreign_source(i).port));
        return l;
      })
      .def_prop_ro("record", [](nb::handle self) {
        size_t shape[1] = {64};
        return nb::cast(nb::ndarray<nb::numpy, double, nb::shape<64>>(nb::cast<PyLink&>(self).rec, 1, shape, self));
      }, "the record of the last stepped tick (64 values, a view updated in place; layout: RECORD)")
#ifdef MPIC_WITH_ARM
      .def("configure",
           [](PyLink& s, nb::object arm, double period, double dt, const std::string& wrench, double status_brake) {
             auto& a = nb::cast<PyArmController&>(arm);
             if (a.ctrl.dof() != 7) throw nb::value_error("configure: a 7-joint arm controller");
             if (!(period > 0) || !(dt > 0)) throw nb::value_error("configure: period and dt must be > 0 [s]");
             fri::TickWrench w;
             if (wrench == "torque") w = fri::TickWrench::kExternalTorque;
             else if (wrench == "none") w = fri::TickWrench::kNone;
             else throw nb::value_error(("wrench: '" + wrench + "' (expected 'torque' or 'none')").c_str());
             s.arm_obj = arm;
             s.tick->configure(&a.ctrl, &a.in, &a.out, period, dt, w, status_brake);
           },
           "arm_controller"_a, "period"_a, "dt"_a, "wrench"_a, "status_brake"_a)
      .def("start_commanding", [](PyLink& s) { s.tick->start_commanding(); })
      .def("set_reference",
           [](PyLink& s, nb::object P, nb::object V, nb::object A, long k0) {
             using R3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
             R3 p = nb::cast<R3>(P), v = nb::cast<R3>(V), a = nb::cast<R3>(A);
             if (p.shape(2) != 6 || v.shape(0) != p.shape(0) || a.shape(0) != p.shape(0) || v.shape(1) != p.shape(1) ||
                 a.shape(1) != p.shape(1) || v.shape(2) != 6 || a.shape(2) != 6)
               throw nb::value_error("set_reference: P, V, A each (count, H, 6)");
             s.P = P;
             s.V = V;
             s.A = A;
             s.tick->set_reference(p.data(), v.data(), a.data(), k0, static_cast<long>(p.shape(0)),
                                   static_cast<int>(p.shape(1)));
           },
           "P"_a, "V"_a, "A"_a, "k0"_a, "Reference rows of ticks k0.. (each (count, H, 6), kept alive here).")
      .def("covers", [](const PyLink& s, long k) { return s.tick->covers(k); })
      .def("tick",
           [](PyLink& s, double timeout, bool armed, bool brake) {
             {
               nb::gil_scoped_release nogil;
               if (s.prof_n < s.prof_cap) {
                 // profiled: this thread's page faults and preemptions over the tick (the wait included)
                 rusage r0, r1;
                 getrusage(RUSAGE_THREAD, &r0);
                 s.status = s.tick->tick(timeout, armed, brake, s.rec);
                 getrusage(RUSAGE_THREAD, &r1);
                 if (s.status.result == fri::TickResult::kStepped) {
                   double* row = s.prof.get() + s.prof_n++ * PyLink::kProfileCols;
                   row[0] = s.status.compute;
                   for (int k = 0; k < 7; ++k) row[1 + k] = s.status.piece[k];
                   row[8] = static_cast<double>((r1.ru_minflt - r0.ru_minflt) + (r1.ru_majflt - r0.ru_majflt));
                   row[9] = static_cast<double>(r1.ru_nivcsw - r0.ru_nivcsw);
                 }
               } else {
                 s.status = s.tick->tick(timeout, armed, brake, s.rec);
               }
             }
             return static_cast<int>(s.status.result);
           },
           "timeout"_a, "armed"_a, "brake"_a,
           "One tick: 0 timeout, 1 malformed (error), 2 accepted (the caller handles it), 3 stepped "
           "(answered, record filled), 4 the tick's reference rows are missing (t, tick advanced: "
           "set_reference, then step).")
      .def("advance_time",
           [](PyLink& s) {
             s.status = s.tick->advance_time();
             return nb::make_tuple(s.status.t, s.status.tick);
           })
      .def("step",
           [](PyLink& s, bool brake) {
             bool ok;
             {
               nb::gil_scoped_release nogil;
               ok = s.tick->step(brake, s.rec, s.status);
             }
             return ok;
           },
           "brake"_a, "Step, answer and send the current datagram (after tick() returned 4 or advance_time()).")
      .def("record_step",
           [](PyLink& s, nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu> f, double compute) {
             if (f.shape(0) != 6) throw nb::value_error("record_step: f (6,)");
             s.tick->record(f.data(), compute, s.rec);
           },
           "f"_a, "compute"_a, "Record a step made on the caller's path (the arm controller's last output).")
      .def("profile",
           [](PyLink& s, long n) {
             if (n < 0) throw nb::value_error("profile: n >= 0");
             s.prof.reset(n ? new double[static_cast<std::size_t>(n) * PyLink::kProfileCols]() : nullptr);
             s.prof_cap = n;
             s.prof_n = 0;
           },
           "n"_a,
           "Profile the next n ticks stepped in C++ (tick()): set up here, read with profile_data. 0: off.")
      .def_prop_ro("profile_data", [](nb::handle self) {
        PyLink& s = nb::cast<PyLink&>(self);
        size_t shape[2] = {static_cast<size_t>(s.prof_n), static_cast<size_t>(PyLink::kProfileCols)};
        return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<2>>(s.prof.get(), 2, shape, self));
      }, "(ticks, 10) of the profiled ticks: compute, its pieces (read, decode, wrench+reference, step, encode, "
         "send, record) [s], this thread's page faults and involuntary context switches over the tick")
      .def_prop_ro("t", [](const PyLink& s) { return s.status.t; })
      .def_prop_ro("tick_index", [](const PyLink& s) { return s.status.tick; })
      .def_prop_ro("compute", [](const PyLink& s) { return s.status.compute; })
      .def_prop_ro("error", [](const PyLink& s) { return fri::to_string(s.status.error); })
      .def_prop_ro("tau_sent", [](nb::handle self) {
        return arr7(nb::cast<PyLink&>(self).tick->tau_sent(), self);
      }, "the last torques sent (the rate limit's reference), a view")
#endif
      ;
  {
    nb::dict r;
#ifdef MPIC_WITH_ARM
    namespace rc = fri::rec;
    r["t"] = rc::kT; r["p"] = rc::kPos; r["v"] = rc::kVel; r["a"] = rc::kAcc; r["u"] = rc::kU; r["f"] = rc::kF;
    r["p_ref"] = rc::kPRef; r["v_ref"] = rc::kVRef; r["a_ref"] = rc::kARef; r["status"] = rc::kStatus;
    r["slack"] = rc::kSlack; r["solve_time"] = rc::kSolveTime; r["rot"] = rc::kRot; r["q"] = rc::kQ;
    r["dq"] = rc::kDq; r["tau"] = rc::kTau; r["compute"] = rc::kCompute; r["state"] = rc::kState;
    r["quality"] = rc::kQuality;
#endif
    m.attr("RECORD") = r;
  }
}

}  // namespace mpic_py
