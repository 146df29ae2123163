// The FRI UDP link (see include/mpic/fri/link.hpp). POSIX sockets, IPv4.
#include "mpic/fri/link.hpp"

#include <arpa/inet.h>
#include <cerrno>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace mpic {
namespace fri {

Link::~Link() { close(); }

double Link::now() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

int Link::open(std::uint32_t bind_ip, std::uint16_t port) noexcept {
  close();
  int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return errno;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(bind_ip);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    int e = errno;
    ::close(fd);
    return e;
  }
  fd_ = fd;
  locked_ = false;
  peer_ = Endpoint{};
  counters_ = LinkCounters{};
  n_foreign_ = 0;
  return 0;
}

void Link::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void Link::count_foreign(const Endpoint& e) noexcept {
  ++counters_.foreign;
  for (int i = 0; i < n_foreign_; ++i)
    if (foreign_[i] == e) return;
  if (n_foreign_ < kMaxForeignSources) foreign_[n_foreign_++] = e;
}

long Link::receive(double timeout_s, std::uint8_t* buf, std::size_t cap, Endpoint* from) noexcept {
  if (fd_ < 0) return -1;
  const double deadline = now() + (timeout_s > 0.0 && std::isfinite(timeout_s) ? timeout_s : 0.0);
  // busy-poll window [spin_from, spin_to): around the next datagram's due time
  double spin_from = deadline, spin_to = deadline;
  if (spin_ > 0.0 && t_last_ >= 0.0) {
    const double due = t_last_ + spin_period_;
    spin_from = due - spin_;
    spin_to = std::min(due + spin_, deadline);
  }
  bool polled = false, spun = false;
  for (;;) {
    // the datagram may already be there: read first, wait only when the socket is empty
    if (!polled) t_rx_ = now();  // (after a poll: when it returned)
    polled = false;
    sockaddr_in src{};
    socklen_t len = sizeof src;
    ssize_t n = ::recvfrom(fd_, buf, cap, 0, reinterpret_cast<sockaddr*>(&src), &len);
    if (n >= 0) {
      t_read_ = now();
      ++counters_.received;
      Endpoint e{ntohl(src.sin_addr.s_addr), ntohs(src.sin_port)};
      if ((locked_ && e != peer_) || (!locked_ && host_ip_ != 0 && e.ip != host_ip_)) {
        count_foreign(e);
        spun = false;
        continue;  // dropped, never answered; the wait goes on (to the same deadline)
      }
      if (spun) ++spin_hits_;
      t_last_ = t_rx_;
      last_from_ = e;
      if (from) *from = e;
      return static_cast<long>(n);
    }
    if (errno == EINTR) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK) {
      ++counters_.recv_errors;  // e.g. ECONNREFUSED from an ICMP of an earlier send: go on
      if (now() >= deadline) return -1;
      continue;
    }
    const double t = now();
    if (t >= deadline) return -1;
    if (t >= spin_from && t < spin_to) {  // busy-poll: read again at once
      spun = true;
      continue;
    }
    spun = false;
    // sleep until the datagram is there, or (busy-poll) the spin window opens
    const double wake = t < spin_from ? std::min(spin_from, deadline) : deadline;
    const double left = wake - t;
    timespec ts;
    ts.tv_sec = static_cast<time_t>(left);
    ts.tv_nsec = static_cast<long>(std::ceil((left - static_cast<double>(ts.tv_sec)) * 1e9));
    if (ts.tv_nsec >= 1000000000L) {
      ++ts.tv_sec;
      ts.tv_nsec -= 1000000000L;
    }
    pollfd p{fd_, POLLIN, 0};
    ::ppoll(&p, 1, &ts, nullptr);
    t_rx_ = now();
    polled = true;
  }
}

bool Link::send_to(const std::uint8_t* data, std::size_t n, const Endpoint& to) noexcept {
  if (fd_ < 0 || n == 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(to.port);
  a.sin_addr.s_addr = htonl(to.ip);
  ssize_t r;
  do {
    r = ::sendto(fd_, data, n, 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
  } while (r < 0 && errno == EINTR);
  if (r < 0) {
    ++counters_.send_errors;
    counters_.last_send_errno = errno;
    return false;
  }
  ++counters_.sent;
  return true;
}

bool Link::send(const std::uint8_t* data, std::size_t n) noexcept { return send_to(data, n, peer_); }

}  // namespace fri
}  // namespace mpic
