// Loopback UDP sockets of the FRI tests: a peer socket bound to an ephemeral port on 127.0.0.1
// and a datagram sent from it to a port there.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>

namespace mpic_test {

/// A UDP socket bound to 127.0.0.1 on a free port (into *port); recv_timeout_s > 0: its
/// receives time out after that many whole seconds.
inline int loopback_socket(std::uint16_t* port, int recv_timeout_s = 0) {
  int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t n = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  *port = ntohs(a.sin_port);
  if (recv_timeout_s > 0) {
    timeval tv{recv_timeout_s, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  return fd;
}

/// n bytes from fd to 127.0.0.1:port.
inline void send_to(int fd, std::uint16_t port, const void* p, std::size_t n) {
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  ::sendto(fd, p, n, 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
}

/// A text's bytes (no terminator) from fd to 127.0.0.1:port.
inline void send_to(int fd, std::uint16_t port, const char* text) { send_to(fd, port, text, std::strlen(text)); }

}  // namespace mpic_test
