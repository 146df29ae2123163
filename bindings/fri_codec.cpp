// The FRI binding's module constants, real-time memory locking and codec functions
// (mpic._core.fri.encode_* / decode_* / detect_version / crc32 / fuzz_decode).
#include "fri_parts.hpp"

namespace mpic_py {

namespace {

// A message as one datagram by `encode` (fri::encode_monitoring, fri::encode_command); `what`
// names the function in the error of a message that does not fit.
template <class Msg, class Encode>
nb::bytes encoded(const Msg& msg, const std::string& version, Encode encode, const char* what) {
  const fri::Version ver = parse_version(version);
  std::uint8_t out[fri::kMaxDatagram];
  const std::size_t n = encode(msg, ver, out, sizeof out);
  if (!n) throw nb::value_error((std::string(what) + ": does not fit in 1500 bytes or a field is beyond its cap").c_str());
  return nb::bytes(reinterpret_cast<const char*>(out), n);
}

// One datagram by `decode` (fri::decode_monitoring, fri::decode_command): (error text, the dict
// `to_dict` makes of what was read). The message is large: on the heap, not the stack.
template <class Msg, class Decode, class ToDict>
nb::tuple decoded(nb::handle data, const std::string& version, Decode decode, ToDict to_dict) {
  const View v = view(data);
  const fri::Version ver = parse_version(version);
  std::unique_ptr<Msg> msg(new Msg);
  const fri::Error e = decode(v.p, v.n, ver, *msg);
  nb::dict d = to_dict(*msg, ver);
  return nb::make_tuple(fri::to_string(e), d);
}

}  // namespace

void bind_fri_codec(nb::module_& m) {
  m.attr("MONITOR_MESSAGE_ID") = fri::kMonitorMessageId;
  m.attr("COMMAND_MESSAGE_ID") = fri::kCommandMessageId;
  m.attr("MAX_DATAGRAM") = fri::kMaxDatagram;
  m.attr("SESSION_STATES") = nb::make_tuple("IDLE", "MONITORING_WAIT", "MONITORING_READY", "COMMANDING_WAIT",
                                            "COMMANDING_ACTIVE");
  m.attr("QUALITIES") = nb::make_tuple("POOR", "FAIR", "GOOD", "EXCELLENT");
  nb::list errs;
  for (int i = 0; i < fri::kErrorCount; ++i) errs.append(fri::to_string(static_cast<fri::Error>(i)));
  m.attr("ERRORS") = nb::tuple(errs);
  m.def(
      "lock_memory",
      [](long stack_bytes) {
        // real-time memory setup (as a robot loop does it): no heap trimming, no mmap'ed
        // allocations (freed memory stays mapped), every page of the process locked in RAM now
        // and later (no page faults in the loop), and `stack_bytes` of this thread's stack
        // touched so that its pages are mapped (and so locked) before the loop
        if (stack_bytes < 0 || stack_bytes > (64L << 20)) throw nb::value_error("stack_bytes: 0 .. 64 MiB");
        mallopt(M_TRIM_THRESHOLD, -1);
        mallopt(M_MMAP_MAX, 0);
        std::string err;
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) err = std::strerror(errno);
        if (stack_bytes > 0) {
          volatile unsigned char* p = static_cast<volatile unsigned char*>(alloca(static_cast<std::size_t>(stack_bytes)));
          for (long i = 0; i < stack_bytes; i += 4096) p[i] = 0;
          p[stack_bytes - 1] = 0;
        }
        return err;
      },
      "stack_bytes"_a = 512 * 1024,
      "mlockall(MCL_CURRENT | MCL_FUTURE), no heap trimming / mmap'ed allocations (mallopt), and the "
      "stack prefaulted: '' when done, else why mlockall was refused (e.g. RLIMIT_MEMLOCK).");
  m.def("unlock_memory", []() {
    munlockall();
    mallopt(M_TRIM_THRESHOLD, 128 * 1024);
    mallopt(M_MMAP_MAX, 65536);
  }, "Undo lock_memory (glibc's default thresholds).");
  m.def("crc32", [](nb::handle data) { View v = view(data); return fri::crc32(v.p, v.n); }, "data"_a,
        "Standard reflected CRC-32 (zlib.crc32).");
  m.def("encode_monitoring",
        [](const nb::dict& d, const std::string& version) {
          return encoded(monitoring_from(d), version, fri::encode_monitoring, "encode_monitoring");
        },
        "message"_a, "version"_a, "A monitoring message (dict of the protocol's field names) as one datagram.");
  m.def("encode_command",
        [](const nb::dict& d, const std::string& version) {
          return encoded(command_from(d), version, fri::encode_command, "encode_command");
        },
        "message"_a, "version"_a, "A command message (dict) as one datagram.");
  m.def("decode_monitoring",
        [](nb::handle data, const std::string& version) {
          return decoded<fri::MonitoringMessage>(data, version, fri::decode_monitoring, monitoring_dict);
        },
        "data"_a, "version"_a, "(error text, 'ok' when valid; dict of what was read).");
  m.def("decode_command",
        [](nb::handle data, const std::string& version) {
          return decoded<fri::CommandMessage>(data, version, fri::decode_command, command_dict);
        },
        "data"_a, "version"_a, "(error text; dict of what was read).");
  m.def("detect_version",
        [](nb::handle data) -> nb::object {
          View v = view(data);
          auto* scratch = new fri::MonitoringMessage;
          fri::Version ver;
          bool sure = false;
          bool ok = fri::detect_version(v.p, v.n, *scratch, ver, sure);
          delete scratch;
          if (!ok) return nb::none();
          return nb::make_tuple(version_name(ver), sure);
        },
        "data"_a, "(version, sure) a robot datagram shows, or None.");
  m.def("fuzz_decode",
        [](nb::handle data, const std::string& version) {
          // decode one datagram both ways without building Python objects (the fuzz test):
          // (monitoring error, command error, all doubles read finite or error reported)
          View v = view(data);
          fri::Version ver = parse_version(version);
          static fri::MonitoringMessage mm;
          static fri::CommandMessage cm;
          fri::Error a, b;
          {
            nb::gil_scoped_release nogil;
            a = fri::decode_monitoring(v.p, v.n, ver, mm);
            b = fri::decode_command(v.p, v.n, ver, cm);
          }
          return nb::make_tuple(fri::to_string(a), fri::to_string(b));
        },
        "data"_a, "version"_a);
}

}  // namespace mpic_py
