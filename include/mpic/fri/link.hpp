// The FRI UDP link (the controller PC's side): one socket, opened and bound at setup, that
// receives one robot datagram at a time with a bounded wait, locks onto the robot's address,
// drops and counts datagrams from any other source, and sends the answers to the locked robot.
//
// Who it listens to (FRI facts, section 1): a host IP given at setup (any source port; KUKA's own
// client given a host also wants source port = its port, reported as `port_differs`), else the
// first source the caller accepts with lock_peer() (the source of the first datagram that
// starts a session). Until then every source is received. Datagrams from other sources are
// never returned (so never answered): counted in `foreign`, the first 16 distinct sources kept.
// Setup (open) may fail and returns the errno; receive() and send() never throw, allocate
// nothing and wait at most the timeout given (ppoll, nanosecond timeout).
//
// Busy-poll receive (set_busy_poll, off by default): the wait sleeps in ppoll until `spin`
// before the robot's next datagram is due (the last datagram's arrival + the send period), then
// spins on the non-blocking socket, keeping the core awake and its caches warm, until the
// datagram is there or `spin` after it was due; then it sleeps again. The core is held at most
// 2 x spin per period; spin = period: the whole period (the core never idles between datagrams).
#pragma once

#include <cstddef>
#include <cstdint>

namespace mpic {
namespace fri {

/// An IPv4 address and port, host byte order.
struct Endpoint {
  std::uint32_t ip = 0;
  std::uint16_t port = 0;
  bool operator==(const Endpoint& o) const noexcept { return ip == o.ip && port == o.port; }
  bool operator!=(const Endpoint& o) const noexcept { return !(*this == o); }
};

struct LinkCounters {
  std::uint64_t received = 0;      ///< datagrams read from the socket (any source)
  std::uint64_t foreign = 0;       ///< of them, from a source other than the robot: dropped
  std::uint64_t sent = 0;          ///< answers sent
  std::uint64_t send_errors = 0;   ///< sendto failed (a full buffer, an unreachable robot)
  std::uint64_t recv_errors = 0;   ///< recvfrom failed (e.g. ICMP port unreachable of an earlier send)
  int last_send_errno = 0;
};

class Link {
 public:
  static constexpr int kMaxForeignSources = 16;
  Link() noexcept = default;
  ~Link();
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  /// Setup: a non-blocking UDP socket bound to bind_ip:port (host order; 0 = any). Returns 0 or
  /// the errno. Closes a socket opened before.
  int open(std::uint32_t bind_ip, std::uint16_t port) noexcept;
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }
  int fd() const noexcept { return fd_; }
  /// Only this IP (any port) is received until lock_peer(); 0 = none given.
  void set_host(std::uint32_t ip) noexcept { host_ip_ = ip; }
  /// Lock onto the robot: from now on only `peer` is received, and answers go to it.
  void lock_peer(const Endpoint& peer) noexcept {
    peer_ = peer;
    locked_ = true;
  }
  bool locked() const noexcept { return locked_; }
  const Endpoint& peer() const noexcept { return peer_; }

  /// Wait up to timeout_s [s] (<= 0: do not wait) for one datagram from the robot and copy it to
  /// buf. Returns its size (>= 0) and its source in `from`, -1 when none came in time (a
  /// datagram longer than cap is cut to cap). t_rx() is when the wait ended with a
  /// datagram there [s, CLOCK_MONOTONIC]. Foreign datagrams are dropped and the wait goes on.
  long receive(double timeout_s, std::uint8_t* buf, std::size_t cap, Endpoint* from = nullptr) noexcept;
  /// Send n bytes to the locked robot (or `to`). False (counted) on error.
  bool send(const std::uint8_t* data, std::size_t n) noexcept;
  bool send_to(const std::uint8_t* data, std::size_t n, const Endpoint& to) noexcept;
  double t_rx() const noexcept { return t_rx_; }
  /// When the last datagram from the robot was there [s, CLOCK_MONOTONIC]; < 0 before the first.
  double t_last() const noexcept { return t_last_; }
  /// When the last datagram returned had been read (after recvfrom) [s, CLOCK_MONOTONIC].
  double t_read() const noexcept { return t_read_; }
  /// Busy-poll receive: spin [s] around the next datagram's due time (last arrival + period [s]);
  /// spin <= 0: off (sleep in ppoll until the datagram is there); spin >= period: spins the
  /// whole period.
  void set_busy_poll(double spin, double period) noexcept {
    spin_ = spin > 0.0 && period > 0.0 ? spin : 0.0;
    spin_period_ = period > 0.0 ? period : 0.0;
  }
  double busy_poll() const noexcept { return spin_; }
  std::uint64_t spin_hits() const noexcept { return spin_hits_; }  ///< datagrams caught spinning
  const Endpoint& last_source() const noexcept { return last_from_; }  ///< of the last datagram returned

  const LinkCounters& counters() const noexcept { return counters_; }
  int foreign_source_count() const noexcept { return n_foreign_; }
  const Endpoint& foreign_source(int i) const noexcept { return foreign_[i]; }

  static double now() noexcept;  ///< CLOCK_MONOTONIC [s] (Python's time.perf_counter on Linux)

 private:
  void count_foreign(const Endpoint& e) noexcept;
  int fd_ = -1;
  std::uint32_t host_ip_ = 0;
  Endpoint peer_, last_from_;
  bool locked_ = false;
  double t_rx_ = 0.0, t_read_ = 0.0;
  double spin_ = 0.0, spin_period_ = 0.0, t_last_ = -1.0;
  std::uint64_t spin_hits_ = 0;
  LinkCounters counters_;
  Endpoint foreign_[kMaxForeignSources];
  int n_foreign_ = 0;
};

}  // namespace fri
}  // namespace mpic
