// FRI wire codec: the protobuf (proto2) encoding of the two LBR messages, byte-compatible with the
// robot's and the vendor client's encoder (nanopb 0.2.8 rules), and the 2.7 frame
// [u32 LE length][protobuf][u32 LE CRC-32 of the protobuf bytes].
//
// Encoding rules (from the protocol facts): fields in ascending field-number order; required
// fields always written; JointValues.value unpacked (tag 0x09 + 8 bytes per joint, 7 joints);
// CartesianVector.element, Transformation matrix / quaternion elements and RobotInfo.driveState
// packed; int32 / enum values sign-extended to 64-bit varints (as protobuf does).
// Decoding: JointValues and driveState accepted packed or unpacked; unknown fields skipped;
// a known field with the wrong wire type, a truncated field, a missing required field, an array
// beyond its cap, a joint array without exactly 7 values, a wrong message identifier, an
// out-of-range session state / quality or a non-finite double is an error code, never an
// exception. Nothing here allocates; every function is noexcept.
//
// Intended deviations from the vendor client's decoder (all of them stricter, so that nothing
// the controller acts on is a guess): a session state or quality out of range (kBadEnum), a
// JointValues with other than 7 values (kJointCount; the vendor client stores them at a running
// index and later arrays come out rotated), a non-finite double (kNonFinite) and a known field
// with the wrong wire type (kProtobuf) are rejected. Trailing bytes after a valid 2.7 frame are
// accepted, as the frame's own length says where the protobuf ends.
// Encoder limit: an open sub-message reserves 5 length bytes until it is closed, so a message
// within about 4 bytes per nesting level (<= 4 levels) of `cap` is refused (0) although it
// would fit; real messages are 143-475 bytes against the 1500-byte cap.
#pragma once

#include "mpic/fri/messages.hpp"

#include <cstddef>
#include <cstdint>

namespace mpic {
namespace fri {

enum class Error : std::uint8_t {
  kOk = 0,
  kEmpty,            ///< zero-length datagram
  kTooLong,          ///< larger than the 1500-byte buffer
  kFrame,            ///< 2.7: the length prefix does not fit the datagram (short datagram)
  kCrc,              ///< 2.7: CRC-32 mismatch
  kProtobuf,         ///< truncated field, bad varint, invalid / mismatched wire type
  kMissingRequired,  ///< a required field is absent
  kOverflow,         ///< an array or string beyond its cap
  kJointCount,       ///< a joint array without exactly 7 values
  kWrongId,          ///< header.messageIdentifier is not the expected one
  kBadEnum,          ///< session state or quality out of range
  kNonFinite,        ///< a NaN or infinite double
  kBufferTooSmall,   ///< encode: the output does not fit
};
constexpr int kErrorCount = 13;
const char* to_string(Error e) noexcept;

/// Standard reflected CRC-32 (poly 0xEDB88320, init and final XOR 0xFFFFFFFF; zlib's crc32).
std::uint32_t crc32(const std::uint8_t* data, std::size_t n) noexcept;

/// Protobuf payload of a datagram: 2.7 strips and checks the frame, others pass it through.
Error unframe(const std::uint8_t* data, std::size_t n, Version v, const std::uint8_t** payload,
              std::size_t* length) noexcept;

/// Decode a whole datagram of version v into out (reset first). The message identifier must be
/// kMonitorMessageId / kCommandMessageId. On an error `out` holds what was read before it.
Error decode_monitoring(const std::uint8_t* data, std::size_t n, Version v, MonitoringMessage& out) noexcept;
Error decode_command(const std::uint8_t* data, std::size_t n, Version v, CommandMessage& out) noexcept;

/// Encode a whole datagram of version v (2.7: framed). Only the fields of v's schema are
/// written. Returns the byte count, 0 when it does not fit in cap.
std::size_t encode_monitoring(const MonitoringMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept;
std::size_t encode_command(const CommandMessage& m, Version v, std::uint8_t* out, std::size_t cap) noexcept;

/// The version a robot's datagram shows: 2.7 when it is a valid frame; else unframed, 1.x when
/// monitorData.commandedJointPosition (1.x only) is present, 2.5 otherwise. `sure` is false when
/// the unframed message carried none of the version-specific fields (1.x: monitorData 3;
/// 2.x: monitorData 9/10, ipoData 2/3). Returns false when no version decodes it.
bool detect_version(const std::uint8_t* data, std::size_t n, MonitoringMessage& scratch, Version& v,
                    bool& sure) noexcept;

}  // namespace fri
}  // namespace mpic
