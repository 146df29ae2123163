// FRI wire codec: the text of each decode / encode error.
#include "mpic/fri/codec.hpp"

namespace mpic {
namespace fri {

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

}  // namespace fri
}  // namespace mpic
