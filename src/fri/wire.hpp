// FRI wire codec, private: the protobuf (proto2) wire primitives the encoders and decoders share.
// The writer (varints, fixed64 doubles, strings, packed doubles and the 5-byte length reservation
// of an open sub-message), the reader (varints, fixed64, length-delimited views, skipping an
// unknown field), the decode context (schema version, first error) and the typed field readers.
// Header-only so that every piece of the codec inlines them as one translation unit did.
// Nothing here allocates or throws.
#pragma once

#include "mpic/fri/codec.hpp"

#include <cmath>
#include <cstring>

namespace mpic {
namespace fri {
namespace detail {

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

inline bool get_varint(Reader& r, Ctx& c, int wt, std::uint64_t& v) noexcept {
  if (wt != kVarint) return c.fail(Error::kProtobuf);
  if (!r.varint(v)) return c.fail(Error::kProtobuf);
  return true;
}
inline bool get_u32(Reader& r, Ctx& c, int wt, std::uint32_t& out) noexcept {
  std::uint64_t v;
  if (!get_varint(r, c, wt, v)) return false;
  out = static_cast<std::uint32_t>(v);
  return true;
}
inline bool get_i32(Reader& r, Ctx& c, int wt, std::int32_t& out) noexcept {
  std::uint64_t v;
  if (!get_varint(r, c, wt, v)) return false;
  out = static_cast<std::int32_t>(static_cast<std::uint32_t>(v));
  return true;
}
inline bool get_double(Reader& r, Ctx& c, int wt, double& out) noexcept {
  if (wt != kFixed64) return c.fail(Error::kProtobuf);
  if (!r.fixed64(out)) return c.fail(Error::kProtobuf);
  return true;
}
inline bool get_sub(Reader& r, Ctx& c, int wt, Reader& sub) noexcept {
  if (wt != kLen) return c.fail(Error::kProtobuf);
  if (!r.length(sub)) return c.fail(Error::kProtobuf);
  return true;
}
inline bool skip(Reader& r, Ctx& c, int wt) noexcept { return r.skip(wt) ? true : c.fail(Error::kProtobuf); }

// A repeated double, packed (wt 2) or one unpacked element (wt 1), appended at values[count].
inline bool get_repeated_double(Reader& r, Ctx& c, int wt, double* values, int& count, int cap) noexcept {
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
    double d = 0.0;  // always read: the run is a multiple of 8 bytes
    s.fixed64(d);
    if (count >= cap) return c.fail(Error::kOverflow);
    values[count++] = d;
  }
  return true;
}

inline bool get_repeated_enum(Reader& r, Ctx& c, int wt, std::int32_t* values, int& count, int cap) noexcept {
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

inline bool get_string(Reader& r, Ctx& c, int wt, char* out) noexcept {
  Reader s;
  if (!get_sub(r, c, wt, s)) return false;
  std::size_t n = static_cast<std::size_t>(s.end - s.p);
  if (n > static_cast<std::size_t>(kMaxName)) return c.fail(Error::kOverflow);
  std::memcpy(out, s.p, n);
  out[n] = 0;
  return true;
}

inline bool finite(double d) noexcept { return std::isfinite(d); }

}  // namespace detail
}  // namespace fri
}  // namespace mpic
