// FRI wire codec: the decoder of the LBR command message (client -> robot), CommandData by the
// schema of version v.
#include "codec_parts.hpp"

namespace mpic {
namespace fri {
namespace {

using namespace detail;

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

}  // namespace

Error decode_command(const std::uint8_t* data, std::size_t n, Version v, CommandMessage& out) noexcept {
  return decode_any(data, n, v, out, kCommandMessageId,
                    [](Reader& r, Ctx& c, CommandMessage& m) { dec_command(r, c, m); });
}

}  // namespace fri
}  // namespace mpic
