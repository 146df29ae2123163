// FRI wire codec: the encoder of the LBR command message (client -> robot); only the fields of
// version v's schema are written, in ascending field order, 2.7 framed.
#include "codec_parts.hpp"

namespace mpic {
namespace fri {

using namespace detail;

std::size_t encode_command(const CommandMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept {
  const bool v2 = schema2(v);
  return encode_message(v, m.end_of_message_data, out, cap, [&](Writer& w) {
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
  });
}

}  // namespace fri
}  // namespace mpic
