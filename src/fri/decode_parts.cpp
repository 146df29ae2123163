// FRI wire codec: the decoders of the sub-messages both LBR messages share (codec_parts.hpp).
// Required fields are tracked in a `seen` mask; a joint array must carry exactly 7 values.
#include "codec_parts.hpp"

namespace mpic {
namespace fri {
namespace detail {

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

}  // namespace detail
}  // namespace fri
}  // namespace mpic
