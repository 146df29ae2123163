// FRI wire codec, private: the sub-messages both LBR messages share (Header, JointValues,
// TimeStamp, CartesianVector, Transformation, RedundancyInformation, IOValue, MessageEndOf),
// their encoders (encode_parts.cpp) and decoders (decode_parts.cpp), the 2.7 frame around an
// encoded message (frame.cpp) and the decode driver both messages run through.
#pragma once

#include "wire.hpp"

namespace mpic {
namespace fri {
namespace detail {

// ---- encoders (encode_parts.cpp): each writes field `field` of the enclosing message
void put_header(Writer& w, const Header& h) noexcept;
void put_joints(Writer& w, int field, const JointValues& j) noexcept;
void put_timestamp(Writer& w, int field, const TimeStamp& t) noexcept;
void put_cartesian(Writer& w, int field, const CartesianVector& c) noexcept;
void put_transformation(Writer& w, int field, const Transformation& t, int cap) noexcept;
void put_redundancy(Writer& w, int field, const RedundancyInformation& r) noexcept;
void put_io(Writer& w, int field, const IOValue& io) noexcept;
void put_end_of(Writer& w, const MessageEndOf& e) noexcept;

// ---- the 2.7 frame (frame.cpp): the message was written 4 bytes into `out`; writes the length
// prefix and the CRC-32 behind it. Returns the datagram's byte count, 0 when it does not fit.
std::size_t frame_up(Writer& w, std::uint8_t* out, std::size_t cap, Version v) noexcept;

// One message into `out` (cap bytes, kMaxDatagram at the most): the 2.7 frame's 4 + 4 bytes kept
// free, `body(w)` writes the message's fields, then the MessageEndOf (versions before 2.7) and the
// frame. Returns the datagram's byte count, 0 when it does not fit or a field is beyond its cap.
template <class Body>
std::size_t encode_message(Version v, const MessageEndOf& end_of, std::uint8_t* out, std::size_t cap,
                           Body body) noexcept {
  if (cap > kMaxDatagram) cap = kMaxDatagram;
  const std::size_t off = v == Version::k27 ? 4 : 0;
  if (cap < off + 8) return 0;
  Writer w{out + off, out + cap - off};
  body(w);
  if (v != Version::k27) put_end_of(w, end_of);
  return frame_up(w, out, cap, v);
}

// ---- decoders (decode_parts.cpp): each reads one sub-message's bytes `r`
bool dec_header(Reader r, Ctx& c, Header& h) noexcept;
bool dec_joints(Reader r, Ctx& c, JointValues& j) noexcept;
bool dec_timestamp(Reader r, Ctx& c, TimeStamp& t) noexcept;
bool dec_cartesian(Reader r, Ctx& c, CartesianVector& v) noexcept;
bool dec_transformation(Reader r, Ctx& c, Transformation& t) noexcept;
bool dec_redundancy(Reader r, Ctx& c, RedundancyInformation& ri) noexcept;
bool dec_io(Reader r, Ctx& c, IOValue& io) noexcept;
bool dec_end_of(Reader r, Ctx& c, MessageEndOf& e) noexcept;

// A whole datagram: reset `out`, unframe, run the message decoder `fn`, check the identifier.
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

}  // namespace detail
}  // namespace fri
}  // namespace mpic
