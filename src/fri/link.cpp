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
  bool polled = false;
  for (;;) {
    // the datagram may already be there: read first, wait only when the socket is empty
    if (!polled) t_rx_ = now();  // (after a poll: when it returned)
    polled = false;
    sockaddr_in src{};
    socklen_t len = sizeof src;
    ssize_t n = ::recvfrom(fd_, buf, cap, 0, reinterpret_cast<sockaddr*>(&src), &len);
    if (n >= 0) {
      ++counters_.received;
      Endpoint e{ntohl(src.sin_addr.s_addr), ntohs(src.sin_port)};
      if ((locked_ && e != peer_) || (!locked_ && host_ip_ != 0 && e.ip != host_ip_)) {
        count_foreign(e);
        continue;  // dropped, never answered; the wait goes on (to the same deadline)
      }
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
    const double left = deadline - now();
    if (left <= 0.0) return -1;
    pollfd p{fd_, POLLIN, 0};
    // poll's resolution is 1 ms: rounded up, so that a 0.3 ms wait does not return at once
    int ms = static_cast<int>(std::ceil(left * 1e3));
    ::poll(&p, 1, ms);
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
