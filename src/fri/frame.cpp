// FRI wire codec: the 2.7 frame [u32 LE length][protobuf][u32 LE CRC-32 of the protobuf bytes],
// written around an encoded message (frame_up) and checked and stripped from a datagram (unframe).
#include "codec_parts.hpp"

namespace mpic {
namespace fri {
namespace detail {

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

}  // namespace detail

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

}  // namespace fri
}  // namespace mpic
