// FRI wire codec (see include/mpic/fri/codec.hpp): a small proto2 reader/writer over fixed
// buffers, no allocation, no exceptions.
#include "mpic/fri/codec.hpp"

#include <cmath>
#include <cstring>

namespace mpic {
namespace fri {
namespace {

// Wire types
constexpr int kVarint = 0, kFixed64 = 1, kLen = 2, kFixed32 = 5;

// ------------------------------------------------------------------ writer
struct Writer {
  std::uint8_t* p;
  std::uint8_t* end;
  bool ok = true;

  void byte(std::uint8_t b) noexcept {
    if (p < end) *p++ = b; else ok = false;
  }
  void varint(std::uint64_t v) noexcept {
    while (v >= 0x80) { byte(static_cast<std::uint8_t>(v | 0x80)); v >>= 7; }
    byte(static_cast<std::uint8_t>(v));
  }
  void tag(int field, int wt) noexcept { varint((static_cast<std::uint64_t>(field) << 3) | wt); }
  void u32(int field, std::uint32_t v) noexcept { tag(field, kVarint); varint(v); }
  void i32(int field, std::int32_t v) noexcept {  // int32 / enum: sign-extended
    tag(field, kVarint);
    varint(static_cast<std::uint64_t>(static_cast<std::int64_t>(v)));
  }
  void u64(int field, std::uint64_t v) noexcept { tag(field, kVarint); varint(v); }
  void raw64(double d) noexcept {
    std::uint64_t b;
    std::memcpy(&b, &d, 8);
    for (int i = 0; i < 8; ++i) byte(static_cast<std::uint8_t>(b >> (8 * i)));
  }
  void dbl(int field, double d) noexcept { tag(field, kFixed64); raw64(d); }
  void str(int field, const char* s) noexcept {
    std::size_t n = strnlen(s, kMaxName + 1);
    if (n > static_cast<std::size_t>(kMaxName)) { ok = false; return; }
    tag(field, kLen);
    varint(n);
    for (std::size_t i = 0; i < n; ++i) byte(static_cast<std::uint8_t>(s[i]));
  }
  void packed_doubles(int field, const double* v, int n) noexcept {
    if (n <= 0) return;  // an empty packed field is not written
    tag(field, kLen);
    varint(8u * static_cast<unsigned>(n));
    for (int i = 0; i < n; ++i) raw64(v[i]);
  }
  // Sub-message: the body is written 5 bytes further on, then moved behind its length.
  std::uint8_t* begin(int field) noexcept {
    tag(field, kLen);
    std::uint8_t* at = p;
    if (end - p < 5) { ok = false; p = end; return at; }
    p += 5;
    return at;
  }
  void finish(std::uint8_t* at) noexcept {
    if (!ok) return;
    std::size_t len = static_cast<std::size_t>(p - (at + 5));
    std::uint8_t hdr[5];
    int k = 0;
    std::uint64_t v = len;
    while (v >= 0x80) { hdr[k++] = static_cast<std::uint8_t>(v | 0x80); v >>= 7; }
    hdr[k++] = static_cast<std::uint8_t>(v);
    std::memcpy(at, hdr, k);
    std::memmove(at + k, at + 5, len);
    p = at + k + len;
  }
};

void put_header(Writer& w, const Header& h) noexcept {
  auto* s = w.begin(1);
  w.u32(1, h.message_identifier);
  w.u32(2, h.sequence_counter);
  w.u32(3, h.reflected_sequence_counter);
  w.finish(s);
}

void put_joints(Writer& w, int field, const JointValues& j) noexcept {
  if (!j.has) return;
  auto* s = w.begin(field);
  for (int i = 0; i < kJoints; ++i) w.dbl(1, j.value[i]);  // unpacked
  w.finish(s);
}

void put_timestamp(Writer& w, int field, const TimeStamp& t) noexcept {
  if (!t.has) return;
  auto* s = w.begin(field);
  w.u32(1, t.sec);
  w.u32(2, t.nanosec);
  w.finish(s);
}

void put_cartesian(Writer& w, int field, const CartesianVector& c) noexcept {
  if (!c.has) return;
  auto* s = w.begin(field);
  if (c.count < 0 || c.count > 6) w.ok = false;  // an error, never a clamp
  w.packed_doubles(1, c.element, c.count < 0 ? 0 : (c.count > 6 ? 6 : c.count));
  w.finish(s);
}

void put_transformation(Writer& w, int field, const Transformation& t, int cap) noexcept {
  auto* s = w.begin(field);
  w.str(1, t.name);
  if (t.count < 0 || t.count > cap) w.ok = false;  // an error; never read past value[12]
  const int n = t.count < 0 ? 0 : (t.count > cap ? cap : t.count);
  w.packed_doubles(2, t.value, n);
  put_timestamp(w, 3, t.timestamp);
  w.finish(s);
}

void put_redundancy(Writer& w, int field, const RedundancyInformation& r) noexcept {
  if (!r.has) return;
  auto* s = w.begin(field);
  w.i32(1, r.strategy);
  w.dbl(2, r.value);
  w.finish(s);
}

void put_io(Writer& w, int field, const IOValue& io) noexcept {
  auto* s = w.begin(field);
  w.str(1, io.name);
  w.i32(2, io.type);
  w.i32(3, io.direction);
  if (io.has_digital_value) w.u64(4, io.digital_value);
  if (io.has_analog_value) w.dbl(5, io.analog_value);
  w.finish(s);
}

void put_end_of(Writer& w, const MessageEndOf& e) noexcept {
  if (!e.has) return;
  auto* s = w.begin(15);
  if (e.has_message_length) w.i32(1, e.message_length);
  if (e.has_checksum) {
    auto* c = w.begin(2);
    if (e.has_crc32) w.i32(1, e.crc32);
    w.finish(c);
  }
  w.finish(s);
}

std::size_t frame_up(Writer& w, std::uint8_t* out, std::size_t cap, Version v) noexcept {
  if (!w.ok) return 0;
  if (v != Version::k27) return static_cast<std::size_t>(w.p - out);
  std::size_t n = static_cast<std::size_t>(w.p - (out + 4));
  if (cap < n + 8) return 0;
  std::uint32_t c = crc32(out + 4, n);
  for (int i = 0; i < 4; ++i) out[i] = static_cast<std::uint8_t>(n >> (8 * i));
  for (int i = 0; i < 4; ++i) out[4 + n + i] = static_cast<std::uint8_t>(c >> (8 * i));
  return n + 8;
}

// ------------------------------------------------------------------ reader
struct Reader {
  const std::uint8_t* p;
  const std::uint8_t* end;

  bool varint(std::uint64_t& v) noexcept {
    v = 0;
    for (int s = 0; s < 70; s += 7) {
      if (p >= end) return false;
      std::uint8_t b = *p++;
      if (s == 63 && b > 1) return false;
      v |= static_cast<std::uint64_t>(b & 0x7f) << s;
      if (!(b & 0x80)) return true;
    }
    return false;
  }
  bool fixed64(double& d) noexcept {
    if (end - p < 8) return false;
    std::uint64_t b = 0;
    for (int i = 0; i < 8; ++i) b |= static_cast<std::uint64_t>(p[i]) << (8 * i);
    p += 8;
    std::memcpy(&d, &b, 8);
    return true;
  }
  bool length(Reader& sub) noexcept {
    std::uint64_t n;
    if (!varint(n) || n > static_cast<std::uint64_t>(end - p)) return false;
    sub.p = p;
    sub.end = p + n;
    p += n;
    return true;
  }
  bool skip(int wt) noexcept {
    std::uint64_t v;
    switch (wt) {
      case kVarint: return varint(v);
      case kFixed64: if (end - p < 8) return false; p += 8; return true;
      case kFixed32: if (end - p < 4) return false; p += 4; return true;
      case kLen: { Reader s; return length(s); }
      default: return false;  // groups (3, 4) and 6, 7 are invalid here
    }
  }
};

// The decode context: schema version and the first error.
struct Ctx {
  Version v;
  Error err = Error::kOk;
  bool fail(Error e) noexcept { if (err == Error::kOk) err = e; return false; }
};

#define MPIC_FRI_TAG(r, ctx)                                              \
  std::uint64_t key;                                                      \
  if (!(r).varint(key) || key > 0xffffffffull) return (ctx).fail(Error::kProtobuf); \
  const int field = static_cast<int>(key >> 3), wt = static_cast<int>(key & 7); \
  if (field == 0) return (ctx).fail(Error::kProtobuf)

bool get_varint(Reader& r, Ctx& c, int wt, std::uint64_t& v) noexcept {
  if (wt != kVarint) return c.fail(Error::kProtobuf);
  if (!r.varint(v)) return c.fail(Error::kProtobuf);
  return true;
}
bool get_u32(Reader& r, Ctx& c, int wt, std::uint32_t& out) noexcept {
  std::uint64_t v;
  if (!get_varint(r, c, wt, v)) return false;
  out = static_cast<std::uint32_t>(v);
  return true;
}
bool get_i32(Reader& r, Ctx& c, int wt, std::int32_t& out) noexcept {
  std::uint64_t v;
  if (!get_varint(r, c, wt, v)) return false;
  out = static_cast<std::int32_t>(static_cast<std::uint32_t>(v));
  return true;
}
bool get_double(Reader& r, Ctx& c, int wt, double& out) noexcept {
  if (wt != kFixed64) return c.fail(Error::kProtobuf);
  if (!r.fixed64(out)) return c.fail(Error::kProtobuf);
  return true;
}
bool get_sub(Reader& r, Ctx& c, int wt, Reader& sub) noexcept {
  if (wt != kLen) return c.fail(Error::kProtobuf);
  if (!r.length(sub)) return c.fail(Error::kProtobuf);
  return true;
}
bool skip(Reader& r, Ctx& c, int wt) noexcept { return r.skip(wt) ? true : c.fail(Error::kProtobuf); }

// A repeated double, packed (wt 2) or one unpacked element (wt 1), appended at values[count].
bool get_repeated_double(Reader& r, Ctx& c, int wt, double* values, int& count, int cap) noexcept {
  if (wt == kFixed64) {
    double d;
    if (!r.fixed64(d)) return c.fail(Error::kProtobuf);
    if (count >= cap) return c.fail(Error::kOverflow);
    values[count++] = d;
    return true;
  }
  Reader s;
  if (!get_sub(r, c, wt, s)) return false;
  if ((s.end - s.p) % 8 != 0) return c.fail(Error::kProtobuf);
  while (s.p < s.end) {
    double d;
    s.fixed64(d);
    if (count >= cap) return c.fail(Error::kOverflow);
    values[count++] = d;
  }
  return true;
}

bool get_repeated_enum(Reader& r, Ctx& c, int wt, std::int32_t* values, int& count, int cap) noexcept {
  if (wt == kVarint) {
    std::int32_t v;
    if (!get_i32(r, c, wt, v)) return false;
    if (count >= cap) return c.fail(Error::kOverflow);
    values[count++] = v;
    return true;
  }
  Reader s;
  if (!get_sub(r, c, wt, s)) return false;
  while (s.p < s.end) {
    std::uint64_t v;
    if (!s.varint(v)) return c.fail(Error::kProtobuf);
    if (count >= cap) return c.fail(Error::kOverflow);
    values[count++] = static_cast<std::int32_t>(static_cast<std::uint32_t>(v));
  }
  return true;
}

bool get_string(Reader& r, Ctx& c, int wt, char* out) noexcept {
  Reader s;
  if (!get_sub(r, c, wt, s)) return false;
  std::size_t n = static_cast<std::size_t>(s.end - s.p);
  if (n > static_cast<std::size_t>(kMaxName)) return c.fail(Error::kOverflow);
  std::memcpy(out, s.p, n);
  out[n] = 0;
  return true;
}

bool finite(double d) noexcept { return std::isfinite(d); }

bool dec_header(Reader r, Ctx& c, Header& h) noexcept {
  unsigned seen = 0;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_u32(r, c, wt, h.message_identifier)) return false; seen |= 1; break;
      case 2: if (!get_u32(r, c, wt, h.sequence_counter)) return false; seen |= 2; break;
      case 3: if (!get_u32(r, c, wt, h.reflected_sequence_counter)) return false; seen |= 4; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return seen == 7 ? true : c.fail(Error::kMissingRequired);
}

bool dec_joints(Reader r, Ctx& c, JointValues& j) noexcept {
  int n = 0;
  j.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    if (field == 1) {
      if (wt != kFixed64 && wt != kLen) return c.fail(Error::kProtobuf);
      if (wt == kFixed64 && n >= kJoints) return c.fail(Error::kJointCount);
      if (wt == kLen) {  // a packed run: its length must leave room
        Reader peek = r;
        std::uint64_t len;
        if (!peek.varint(len)) return c.fail(Error::kProtobuf);
        if (len / 8 > static_cast<std::uint64_t>(kJoints - n)) return c.fail(Error::kJointCount);
      }
      if (!get_repeated_double(r, c, wt, j.value, n, kJoints)) return false;
    } else if (!skip(r, c, wt)) {
      return false;
    }
  }
  if (n != kJoints) return c.fail(Error::kJointCount);
  for (double d : j.value)
    if (!finite(d)) c.fail(Error::kNonFinite);
  return true;
}

bool dec_timestamp(Reader r, Ctx& c, TimeStamp& t) noexcept {
  unsigned seen = 0;
  t.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_u32(r, c, wt, t.sec)) return false; seen |= 1; break;
      case 2: if (!get_u32(r, c, wt, t.nanosec)) return false; seen |= 2; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return seen == 3 ? true : c.fail(Error::kMissingRequired);
}

bool dec_cartesian(Reader r, Ctx& c, CartesianVector& v) noexcept {
  v.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    if (field == 1) {
      if (wt != kFixed64 && wt != kLen) return c.fail(Error::kProtobuf);
      if (!get_repeated_double(r, c, wt, v.element, v.count, 6)) return false;
    } else if (!skip(r, c, wt)) {
      return false;
    }
  }
  for (int i = 0; i < v.count; ++i)
    if (!finite(v.element[i])) c.fail(Error::kNonFinite);
  return true;
}

bool dec_transformation(Reader r, Ctx& c, Transformation& t) noexcept {
  const int cap = schema2(c.v) ? 7 : 12;
  bool named = false;
  t.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_string(r, c, wt, t.name)) return false; named = true; break;
      case 2:
        if (wt != kFixed64 && wt != kLen) return c.fail(Error::kProtobuf);
        if (!get_repeated_double(r, c, wt, t.value, t.count, cap)) return false;
        break;
      case 3: { Reader s; if (!get_sub(r, c, wt, s) || !dec_timestamp(s, c, t.timestamp)) return false; break; }
      default: if (!skip(r, c, wt)) return false;
    }
  }
  for (int i = 0; i < t.count; ++i)
    if (!finite(t.value[i])) c.fail(Error::kNonFinite);
  return named ? true : c.fail(Error::kMissingRequired);
}

bool dec_redundancy(Reader r, Ctx& c, RedundancyInformation& ri) noexcept {
  unsigned seen = 0;
  ri.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_i32(r, c, wt, ri.strategy)) return false; seen |= 1; break;
      case 2: if (!get_double(r, c, wt, ri.value)) return false; seen |= 2; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  if (!finite(ri.value)) c.fail(Error::kNonFinite);
  return seen == 3 ? true : c.fail(Error::kMissingRequired);
}

bool dec_io(Reader r, Ctx& c, IOValue& io) noexcept {
  unsigned seen = 0;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_string(r, c, wt, io.name)) return false; seen |= 1; break;
      case 2: if (!get_i32(r, c, wt, io.type)) return false; seen |= 2; break;
      case 3: if (!get_i32(r, c, wt, io.direction)) return false; seen |= 4; break;
      case 4: if (!get_varint(r, c, wt, io.digital_value)) return false; io.has_digital_value = true; break;
      case 5: if (!get_double(r, c, wt, io.analog_value)) return false; io.has_analog_value = true; break;
      default: if (!skip(r, c, wt)) return false;
    }
  }
  if (io.has_analog_value && !finite(io.analog_value)) c.fail(Error::kNonFinite);
  return seen == 7 ? true : c.fail(Error::kMissingRequired);
}

bool dec_end_of(Reader r, Ctx& c, MessageEndOf& e) noexcept {
  e.has = true;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    switch (field) {
      case 1: if (!get_i32(r, c, wt, e.message_length)) return false; e.has_message_length = true; break;
      case 2: {
        Reader s;
        if (!get_sub(r, c, wt, s)) return false;
        e.has_checksum = true;
        while (s.p < s.end) {
          std::uint64_t key;
          if (!s.varint(key) || key > 0xffffffffull || (key >> 3) == 0) return c.fail(Error::kProtobuf);
          const int f2 = static_cast<int>(key >> 3), w2 = static_cast<int>(key & 7);
          if (f2 == 1) {
            if (!get_i32(s, c, w2, e.crc32)) return false;
            e.has_crc32 = true;
          } else if (!skip(s, c, w2)) {
            return false;
          }
        }
        break;
      }
      default: if (!skip(r, c, wt)) return false;
    }
  }
  return true;
}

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

bool dec_command(Reader r, Ctx& c, CommandMessage& m) noexcept {
  const bool v2 = schema2(c.v);
  bool header = false;
  while (r.p < r.end) {
    MPIC_FRI_TAG(r, c);
    Reader s;
    if (field == 1) {
      if (!get_sub(r, c, wt, s) || !dec_header(s, c, m.header)) return false;
      header = true;
    } else if (field == 2) {
      if (!get_sub(r, c, wt, s)) return false;
      CommandData& d = m.command_data;
      d.has = true;
      while (s.p < s.end) {
        std::uint64_t key;
        if (!s.varint(key) || key > 0xffffffffull || (key >> 3) == 0) return c.fail(Error::kProtobuf);
        const int f2 = static_cast<int>(key >> 3), w2 = static_cast<int>(key & 7);
        Reader t;
        if (f2 == 1) {
          if (!get_sub(s, c, w2, t) || !dec_joints(t, c, d.joint_position)) return false;
        } else if (f2 == 2) {
          if (!get_sub(s, c, w2, t) || !dec_cartesian(t, c, d.cartesian_wrench_feed_forward)) return false;
        } else if (f2 == 3) {
          if (!get_sub(s, c, w2, t) || !dec_joints(t, c, d.joint_torque)) return false;
        } else if (f2 == 4) {
          if (!get_sub(s, c, w2, t)) return false;
          if (d.commanded_transformation_count >= kMaxTransformations) return c.fail(Error::kOverflow);
          if (!dec_transformation(t, c, d.commanded_transformations[d.commanded_transformation_count++])) return false;
        } else if (f2 == 5) {
          if (!get_sub(s, c, w2, t)) return false;
          if (d.write_io_count >= kMaxIO) return c.fail(Error::kOverflow);
          if (!dec_io(t, c, d.write_io[d.write_io_count++])) return false;
        } else if (f2 == 6 && v2) {
          if (!get_sub(s, c, w2, t) || !dec_transformation(t, c, d.cartesian_pose)) return false;
        } else if (f2 == 7 && v2) {
          if (!get_sub(s, c, w2, t) || !dec_redundancy(t, c, d.redundancy_information)) return false;
        } else if (!skip(s, c, w2)) {
          return false;
        }
      }
    } else if (field == 15 && c.v != Version::k27) {
      if (!get_sub(r, c, wt, s) || !dec_end_of(s, c, m.end_of_message_data)) return false;
    } else if (!skip(r, c, wt)) {
      return false;
    }
  }
  return header ? true : c.fail(Error::kMissingRequired);
}

template <class Msg, class Fn>
Error decode_any(const std::uint8_t* data, std::size_t n, Version v, Msg& out, std::uint32_t id, Fn fn) noexcept {
  out = Msg{};
  const std::uint8_t* payload = nullptr;
  std::size_t len = 0;
  Error e = unframe(data, n, v, &payload, &len);
  if (e != Error::kOk) return e;
  Ctx c{v};
  Reader r{payload, payload + len};
  fn(r, c, out);
  if (c.err == Error::kOk && out.header.message_identifier != id) return Error::kWrongId;
  return c.err;
}

}  // namespace

const char* to_string(Error e) noexcept {
  switch (e) {
    case Error::kOk: return "ok";
    case Error::kEmpty: return "empty datagram";
    case Error::kTooLong: return "datagram longer than 1500 bytes";
    case Error::kFrame: return "2.7 frame length does not fit the datagram";
    case Error::kCrc: return "2.7 frame CRC-32 mismatch";
    case Error::kProtobuf: return "invalid protobuf";
    case Error::kMissingRequired: return "missing required field";
    case Error::kOverflow: return "array or string beyond its cap";
    case Error::kJointCount: return "joint array without exactly 7 values";
    case Error::kWrongId: return "wrong message identifier";
    case Error::kBadEnum: return "session state or quality out of range";
    case Error::kNonFinite: return "non-finite value";
    case Error::kBufferTooSmall: return "output buffer too small";
  }
  return "unknown";
}

std::uint32_t crc32(const std::uint8_t* data, std::size_t n) noexcept {
  struct Table {
    std::uint32_t t[256];
    Table() noexcept {
      for (std::uint32_t i = 0; i < 256; ++i) {
        std::uint32_t c = i;
        for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        t[i] = c;
      }
    }
  };
  static const Table table;  // built once, before the first tick that needs it
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) c = table.t[(c ^ data[i]) & 0xff] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

Error unframe(const std::uint8_t* data, std::size_t n, Version v, const std::uint8_t** payload,
              std::size_t* length) noexcept {
  if (n == 0 || data == nullptr) return Error::kEmpty;
  if (n > kMaxDatagram) return Error::kTooLong;
  if (v != Version::k27) {
    *payload = data;
    *length = n;
    return Error::kOk;
  }
  if (n < 8) return Error::kFrame;
  std::uint32_t len = 0, crc = 0;
  for (int i = 0; i < 4; ++i) len |= static_cast<std::uint32_t>(data[i]) << (8 * i);
  if (static_cast<std::size_t>(len) + 8 > n) return Error::kFrame;
  for (int i = 0; i < 4; ++i) crc |= static_cast<std::uint32_t>(data[4 + len + i]) << (8 * i);
  if (crc32(data + 4, len) != crc) return Error::kCrc;
  *payload = data + 4;
  *length = len;
  return Error::kOk;
}

Error decode_monitoring(const std::uint8_t* data, std::size_t n, Version v, MonitoringMessage& out) noexcept {
  return decode_any(data, n, v, out, kMonitorMessageId,
                    [](Reader& r, Ctx& c, MonitoringMessage& m) { dec_monitoring(r, c, m); });
}

Error decode_command(const std::uint8_t* data, std::size_t n, Version v, CommandMessage& out) noexcept {
  return decode_any(data, n, v, out, kCommandMessageId,
                    [](Reader& r, Ctx& c, CommandMessage& m) { dec_command(r, c, m); });
}

std::size_t encode_command(const CommandMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept {
  if (cap > kMaxDatagram) cap = kMaxDatagram;
  const std::size_t off = v == Version::k27 ? 4 : 0;
  if (cap < off + 8) return 0;
  Writer w{out + off, out + cap - (v == Version::k27 ? 4 : 0)};
  const bool v2 = schema2(v);
  put_header(w, m.header);
  const CommandData& d = m.command_data;
  if (d.has) {
    auto* s = w.begin(2);
    put_joints(w, 1, d.joint_position);
    put_cartesian(w, 2, d.cartesian_wrench_feed_forward);
    put_joints(w, 3, d.joint_torque);
    const int cap_t = v2 ? 7 : 12;
    if (d.commanded_transformation_count > kMaxTransformations || d.write_io_count > kMaxIO) w.ok = false;
    for (int i = 0; i < d.commanded_transformation_count && i < kMaxTransformations; ++i)
      put_transformation(w, 4, d.commanded_transformations[i], cap_t);
    for (int i = 0; i < d.write_io_count && i < kMaxIO; ++i) put_io(w, 5, d.write_io[i]);
    if (v2) {
      if (d.cartesian_pose.has) put_transformation(w, 6, d.cartesian_pose, 7);
      put_redundancy(w, 7, d.redundancy_information);
    }
    w.finish(s);
  }
  if (v != Version::k27) put_end_of(w, m.end_of_message_data);
  return frame_up(w, out, cap, v);
}

std::size_t encode_monitoring(const MonitoringMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept {
  if (cap > kMaxDatagram) cap = kMaxDatagram;
  const std::size_t off = v == Version::k27 ? 4 : 0;
  if (cap < off + 8) return 0;
  Writer w{out + off, out + cap - (v == Version::k27 ? 4 : 0)};
  const bool v2 = schema2(v);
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
  if (v != Version::k27) put_end_of(w, m.end_of_message_data);
  return frame_up(w, out, cap, v);
}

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
