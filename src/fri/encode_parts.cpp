// FRI wire codec: the encoders of the sub-messages both LBR messages share (codec_parts.hpp).
#include "codec_parts.hpp"

namespace mpic {
namespace fri {
namespace detail {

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

}  // namespace detail
}  // namespace fri
}  // namespace mpic
