// FRI codec and client session: the decoder fuzzed with 1e5 random and mutated datagrams (no
// crash, no heap allocation, never a non-finite value accepted), and the session rules of the
// protocol facts (answer per state, counter reflection, receive multiplier, version detection).
#include <gtest/gtest.h>

#include <mpic/fri/client.hpp>
#include <mpic/fri/codec.hpp>
#include <mpic/fri/link.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "alloc_tracker.hpp"
#include "loopback_udp.hpp"

namespace fri = mpic::fri;

namespace {

fri::MonitoringMessage random_monitoring(std::mt19937_64& rng, fri::Version v, int state) {
  std::uniform_real_distribution<double> u(-3, 3);
  fri::MonitoringMessage m;
  m.header.message_identifier = fri::kMonitorMessageId;
  m.header.sequence_counter = static_cast<std::uint32_t>(rng());
  m.header.reflected_sequence_counter = static_cast<std::uint32_t>(rng());
  m.robot_info.has = true;
  m.robot_info.has_control_mode = true;
  m.robot_info.control_mode = fri::JOINT_IMPEDANCE_CONTROLMODE;
  m.robot_info.drive_state_count = 7;
  for (auto& d : m.robot_info.drive_state) d = fri::ACTIVE;
  m.monitor_data.has = true;
  for (fri::JointValues* j : {&m.monitor_data.measured_joint_position, &m.monitor_data.measured_torque,
                              &m.monitor_data.commanded_torque, &m.monitor_data.external_torque,
                              &m.monitor_data.commanded_joint_position}) {
    j->has = true;
    for (double& x : j->value) x = u(rng);
  }
  m.monitor_data.external_force.has = v == fri::Version::k27;
  m.monitor_data.external_force.count = 6;
  m.monitor_data.read_io_count = static_cast<int>(rng() % 3);
  for (int i = 0; i < m.monitor_data.read_io_count; ++i) {
    std::strcpy(m.monitor_data.read_io[i].name, "Group.IO");
    m.monitor_data.read_io[i].has_analog_value = true;
    m.monitor_data.read_io[i].analog_value = u(rng);
  }
  m.monitor_data.timestamp.has = true;
  m.monitor_data.timestamp.sec = static_cast<std::uint32_t>(rng());
  m.connection_info.has = true;
  m.connection_info.session_state = state;
  m.connection_info.quality = fri::EXCELLENT;
  m.connection_info.has_send_period = true;
  m.connection_info.send_period = 2;
  m.connection_info.has_receive_multiplier = true;
  m.connection_info.receive_multiplier = 1;
  m.ipo_data.has = state >= fri::COMMANDING_WAIT;
  m.ipo_data.joint_position.has = true;
  for (double& x : m.ipo_data.joint_position.value) x = u(rng);
  m.ipo_data.has_client_command_mode = true;
  m.ipo_data.client_command_mode = fri::TORQUE;
  m.ipo_data.has_tracking_performance = true;
  m.ipo_data.tracking_performance = 1.0;
  m.requested_transformation_count = static_cast<int>(rng() % 2);
  std::strcpy(m.requested_transformations[0].name, "tool");
  m.requested_transformations[0].count = fri::schema2(v) ? 7 : 12;
  return m;
}

bool all_finite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

}  // namespace

TEST(FriCodec, FuzzedDatagramsNeverAllocateCrashOrPassNonFinite) {
  std::mt19937_64 rng(20261223);
  const fri::Version versions[] = {fri::Version::k1x, fri::Version::k25, fri::Version::k27};
  // seeds: valid datagrams of each version and state
  std::vector<std::vector<std::uint8_t>> seeds;
  for (fri::Version v : versions)
    for (int s = 0; s <= 4; ++s) {
      std::uint8_t b[fri::kMaxDatagram];
      fri::MonitoringMessage m = random_monitoring(rng, v, s);
      std::size_t n = fri::encode_monitoring(m, v, b, sizeof b);
      ASSERT_GT(n, 0u);
      seeds.emplace_back(b, b + n);
    }
  std::uint8_t buf[fri::kMaxDatagram + 16];
  fri::MonitoringMessage mm;
  fri::CommandMessage cm;
  fri::Client clients[] = {fri::Client(fri::VersionMode::kAuto), fri::Client(fri::VersionMode::k1x),
                           fri::Client(fri::VersionMode::k25), fri::Client(fri::VersionMode::k27)};
  std::uint8_t out[fri::kMaxDatagram];
  const double tau[7] = {1, 2, 3, 4, 5, 6, 7};
  long accepted = 0, rejected = 0;
  std::vector<std::size_t> sizes(100000);
  std::vector<int> kinds(100000);
  for (auto& s : sizes) s = rng() % (fri::kMaxDatagram + 8);
  for (auto& k : kinds) k = static_cast<int>(rng() % 6);
  Tracker t;
  for (int i = 0; i < 100000; ++i) {
    const auto& seed = seeds[rng() % seeds.size()];
    std::size_t n = seed.size();
    std::memcpy(buf, seed.data(), n);
    switch (kinds[i]) {
      case 0: {  // pure random bytes
        n = sizes[i] % 600;
        for (std::size_t k = 0; k < n; ++k) buf[k] = static_cast<std::uint8_t>(rng());
        break;
      }
      case 1: {  // bit flips
        int flips = 1 + static_cast<int>(rng() % 4);
        for (int k = 0; k < flips; ++k) buf[rng() % n] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
        break;
      }
      case 2:  // truncation
        n = rng() % (n + 1);
        break;
      case 3: {  // a random byte run overwritten (e.g. an 8-byte NaN pattern)
        std::size_t at = rng() % n;
        for (std::size_t k = at; k < n && k < at + 8; ++k) buf[k] = (rng() & 1) ? 0xff : static_cast<std::uint8_t>(rng());
        break;
      }
      case 4: {  // bytes inserted
        std::size_t at = rng() % n, m = 1 + rng() % 8;
        if (n + m <= fri::kMaxDatagram) {
          std::memmove(buf + at + m, buf + at, n - at);
          for (std::size_t k = 0; k < m; ++k) buf[at + k] = static_cast<std::uint8_t>(rng());
          n += m;
        }
        break;
      }
      default:  // unchanged (valid)
        break;
    }
    for (fri::Version v : versions) {
      fri::Error e = fri::decode_monitoring(buf, n, v, mm);
      if (e == fri::Error::kOk) {
        ++accepted;
        const auto& md = mm.monitor_data;
        ASSERT_TRUE(all_finite(md.measured_joint_position.value, 7));
        ASSERT_TRUE(all_finite(md.external_torque.value, 7));
        ASSERT_TRUE(all_finite(mm.ipo_data.joint_position.value, 7));
        ASSERT_TRUE(std::isfinite(mm.ipo_data.tracking_performance));
      } else {
        ++rejected;
      }
      (void)fri::decode_command(buf, n, v, cm);
    }
    for (auto& c : clients) {
      c.receive(buf, n);
      ASSERT_TRUE(all_finite(c.measured_position(), 7));
      ASSERT_TRUE(all_finite(c.ipo_position(), 7));
      ASSERT_TRUE(all_finite(c.external_torque(), 7));
      if (c.answer_due()) {
        std::size_t k = c.answer(tau, nullptr, out, sizeof out);
        ASSERT_GT(k, 0u);
        ASSERT_EQ(fri::decode_command(out, k, c.version(), cm), fri::Error::kOk);
      }
    }
  }
  EXPECT_EQ(t.count(), 0) << "heap allocations during decoding";
  EXPECT_GT(accepted, 10000);
  EXPECT_GT(rejected, 100000);
  for (auto& c : clients) {
    EXPECT_EQ(c.counters().received, 100000u);
    EXPECT_EQ(c.counters().accepted + c.counters().malformed, 100000u);
  }
}

TEST(FriClient, StatesCountersAndReceiveMultiplier) {
  std::mt19937_64 rng(5);
  for (fri::Version v : {fri::Version::k1x, fri::Version::k25, fri::Version::k27}) {
    for (std::uint32_t mult : {0u, 1u, 2u, 3u}) {
      fri::Client c(fri::VersionMode::kAuto);
      std::uint8_t b[fri::kMaxDatagram], out[fri::kMaxDatagram];
      std::uint32_t expect_seq = 0, since = 0;
      const double tau[7] = {0.5, -0.5, 1, -1, 2, -2, 3};
      const int states[] = {1, 1, 2, 2, 2, 3, 3, 4, 4, 4, 4, 4, 4, 2, 0};
      std::uint32_t robot_seq = 1000;
      for (int s : states) {
        fri::MonitoringMessage m = random_monitoring(rng, v, s);
        m.header.sequence_counter = robot_seq++;
        m.connection_info.receive_multiplier = mult;
        if (v != fri::Version::k1x) m.monitor_data.commanded_joint_position.has = false;
        std::size_t n = fri::encode_monitoring(m, v, b, sizeof b);
        ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
        ASSERT_EQ(c.version(), v);
        EXPECT_EQ(c.session_state(), s);
        bool due = false;
        if (s != fri::IDLE) {
          ++since;
          if (since >= mult) { due = true; since = 0; }
        }
        ASSERT_EQ(c.answer_due(), due) << "state " << s << " multiplier " << mult;
        if (!due) continue;
        std::size_t k = c.answer(tau, nullptr, out, sizeof out);
        fri::CommandMessage cm;
        ASSERT_EQ(fri::decode_command(out, k, v, cm), fri::Error::kOk);
        EXPECT_EQ(cm.header.sequence_counter, expect_seq++);
        EXPECT_EQ(cm.header.reflected_sequence_counter, m.header.sequence_counter);
        const auto& d = cm.command_data;
        if (s <= fri::MONITORING_READY) {
          if (v == fri::Version::k1x) {
            ASSERT_TRUE(d.joint_position.has);
            for (int i = 0; i < 7; ++i) EXPECT_EQ(d.joint_position.value[i], m.monitor_data.commanded_joint_position.value[i]);
            EXPECT_FALSE(d.joint_torque.has);
          } else {
            EXPECT_FALSE(d.has);  // header only
          }
        } else {
          ASSERT_TRUE(d.joint_position.has && d.joint_torque.has);
          for (int i = 0; i < 7; ++i) {
            EXPECT_EQ(d.joint_position.value[i], m.ipo_data.joint_position.value[i]);
            EXPECT_EQ(d.joint_torque.value[i], s == fri::COMMANDING_ACTIVE ? tau[i] : 0.0);
          }
        }
      }
      EXPECT_EQ(c.answer(tau, nullptr, out, sizeof out), 0u);  // IDLE: nothing
    }
  }
}

TEST(FriClient, NonFiniteTorqueIsReplacedAndMalformedIsCounted) {
  std::mt19937_64 rng(9);
  fri::Client c(fri::VersionMode::k27);
  std::uint8_t b[fri::kMaxDatagram], out[fri::kMaxDatagram];
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k27, fri::COMMANDING_ACTIVE);
  std::size_t n = fri::encode_monitoring(m, fri::Version::k27, b, sizeof b);
  b[n - 1] ^= 1;  // CRC
  EXPECT_EQ(c.receive(b, n), fri::Error::kCrc);
  EXPECT_FALSE(c.answer_due());
  EXPECT_EQ(c.counters().malformed, 1u);
  b[n - 1] ^= 1;
  ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
  double tau[7] = {1, NAN, 3, INFINITY, 5, 6, 7};
  std::size_t k = c.answer(tau, nullptr, out, sizeof out);
  fri::CommandMessage cm;
  ASSERT_EQ(fri::decode_command(out, k, fri::Version::k27, cm), fri::Error::kOk);
  EXPECT_EQ(cm.command_data.joint_torque.value[1], 0.0);
  EXPECT_EQ(cm.command_data.joint_torque.value[3], 0.0);
  EXPECT_EQ(cm.command_data.joint_torque.value[2], 3.0);
  EXPECT_EQ(c.counters().torque_replaced, 2u);
}

// FRI §7 / §3: a 1.x answer in MONITORING_* always carries commandData.jointPosition, the last
// commandedJointPosition received (zeros before the first one; an absent field keeps the values).
TEST(FriClient, OneXMonitoringAnswerAlwaysCarriesJointPosition) {
  std::mt19937_64 rng(21);
  fri::Client c(fri::VersionMode::k1x);
  std::uint8_t b[fri::kMaxDatagram], out[fri::kMaxDatagram];
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k1x, fri::MONITORING_READY);
  m.monitor_data.commanded_joint_position.has = false;
  std::size_t n = fri::encode_monitoring(m, fri::Version::k1x, b, sizeof b);
  ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
  std::size_t k = c.answer(nullptr, nullptr, out, sizeof out);
  fri::CommandMessage cm;
  ASSERT_EQ(fri::decode_command(out, k, fri::Version::k1x, cm), fri::Error::kOk);
  ASSERT_TRUE(cm.command_data.joint_position.has);
  for (int i = 0; i < 7; ++i) EXPECT_EQ(cm.command_data.joint_position.value[i], 0.0);
  m.monitor_data.commanded_joint_position.has = true;  // then the values, kept when absent again
  n = fri::encode_monitoring(m, fri::Version::k1x, b, sizeof b);
  ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
  c.answer(nullptr, nullptr, out, sizeof out);
  m.monitor_data.commanded_joint_position.has = false;
  n = fri::encode_monitoring(m, fri::Version::k1x, b, sizeof b);
  ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
  k = c.answer(nullptr, nullptr, out, sizeof out);
  ASSERT_EQ(fri::decode_command(out, k, fri::Version::k1x, cm), fri::Error::kOk);
  ASSERT_TRUE(cm.command_data.joint_position.has);
  for (int i = 0; i < 7; ++i)
    EXPECT_EQ(cm.command_data.joint_position.value[i], m.monitor_data.commanded_joint_position.value[i]);
}

// Auto-detection: an unsure 2.5 guess (a bare 1.x MONITORING_WAIT) is revised when a datagram
// decodes only as 1.x (a 12-value matrix transformation, beyond the 2.x cap of 7).
TEST(FriClient, AutoDetectionRevisesAnUnsureGuessToOneX) {
  std::mt19937_64 rng(22);
  fri::Client c(fri::VersionMode::kAuto);
  std::uint8_t b[fri::kMaxDatagram];
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k1x, fri::MONITORING_WAIT);
  m.monitor_data.commanded_joint_position.has = false;
  m.requested_transformation_count = 0;
  std::size_t n = fri::encode_monitoring(m, fri::Version::k1x, b, sizeof b);
  ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
  m.requested_transformation_count = 1;
  m.requested_transformations[0].count = 12;
  n = fri::encode_monitoring(m, fri::Version::k1x, b, sizeof b);
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(c.receive(b, n), fri::Error::kOk) << i;
    EXPECT_EQ(c.version(), fri::Version::k1x);
  }
  EXPECT_EQ(c.counters().malformed, 0u);
}

// FRI §9 / §3 on the wire: an absent receiveMultiplier means every message; an absent
// connectionInfo reads as IDLE (no answer); IDLE in the middle of a session is not answered and
// does not advance the multiplier counter.
TEST(FriClient, AbsentMultiplierAbsentConnectionInfoAndIdleMidSession) {
  std::mt19937_64 rng(23);
  for (fri::Version v : {fri::Version::k1x, fri::Version::k25, fri::Version::k27}) {
    fri::Client c(static_cast<fri::VersionMode>(static_cast<std::uint8_t>(v)));
    std::uint8_t b[fri::kMaxDatagram], out[fri::kMaxDatagram];
    fri::MonitoringMessage m = random_monitoring(rng, v, fri::MONITORING_READY);
    m.connection_info.has_receive_multiplier = false;
    std::size_t n = fri::encode_monitoring(m, v, b, sizeof b);
    for (int i = 0; i < 3; ++i) {
      ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
      EXPECT_TRUE(c.answer_due());
      EXPECT_GT(c.answer(nullptr, nullptr, out, sizeof out), 0u);
    }
    m.connection_info.has = false;
    n = fri::encode_monitoring(m, v, b, sizeof b);
    ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
    EXPECT_EQ(c.session_state(), fri::IDLE);
    EXPECT_FALSE(c.answer_due());
    EXPECT_EQ(c.answer(nullptr, nullptr, out, sizeof out), 0u);
    // multiplier 2: READY, IDLE, READY -> the second READY is the answered one
    m = random_monitoring(rng, v, fri::MONITORING_READY);
    m.connection_info.receive_multiplier = 2;
    fri::Client d(static_cast<fri::VersionMode>(static_cast<std::uint8_t>(v)));
    int answered = 0;
    for (int s : {fri::MONITORING_READY, fri::IDLE, fri::MONITORING_READY, fri::IDLE, fri::IDLE,
                  fri::MONITORING_READY, fri::MONITORING_READY}) {
      m.connection_info.session_state = s;
      n = fri::encode_monitoring(m, v, b, sizeof b);
      ASSERT_EQ(d.receive(b, n), fri::Error::kOk);
      if (s == fri::IDLE) EXPECT_FALSE(d.answer_due());
      if (d.answer_due()) {
        ++answered;
        d.answer(nullptr, nullptr, out, sizeof out);
      }
    }
    EXPECT_EQ(answered, 2);
  }
}

// An over-cap array count is an encode error (0 bytes), never a read past the array or a clamp.
TEST(FriCodec, OverCapCountsAreEncodeErrors) {
  std::mt19937_64 rng(24);
  std::uint8_t b[fri::kMaxDatagram];
  for (fri::Version v : {fri::Version::k1x, fri::Version::k25, fri::Version::k27}) {
    fri::MonitoringMessage m = random_monitoring(rng, v, fri::MONITORING_READY);
    m.requested_transformation_count = 1;
    m.requested_transformations[0].count = fri::schema2(v) ? 7 : 12;
    EXPECT_GT(fri::encode_monitoring(m, v, b, sizeof b), 0u);
    m.requested_transformations[0].count = 1000;
    EXPECT_EQ(fri::encode_monitoring(m, v, b, sizeof b), 0u);
    m.requested_transformations[0].count = -1;
    EXPECT_EQ(fri::encode_monitoring(m, v, b, sizeof b), 0u);
  }
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k27, fri::MONITORING_READY);
  m.monitor_data.external_force.count = 7;
  EXPECT_EQ(fri::encode_monitoring(m, fri::Version::k27, b, sizeof b), 0u);
}

// FRI §8: the robot's sequenceCounter is a uint32 that wraps; the answer reflects it across the
// wrap and the receive multiplier keeps its rhythm.
TEST(FriClient, RobotCounterWrapIsReflected) {
  std::mt19937_64 rng(25);
  fri::Client c(fri::VersionMode::k27);
  std::uint8_t b[fri::kMaxDatagram], out[fri::kMaxDatagram];
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k27, fri::MONITORING_READY);
  m.connection_info.receive_multiplier = 2;
  std::uint32_t seq = 0xFFFFFFFCu;
  int answers = 0;
  for (int i = 0; i < 8; ++i, ++seq) {
    m.header.sequence_counter = seq;
    std::size_t n = fri::encode_monitoring(m, fri::Version::k27, b, sizeof b);
    ASSERT_EQ(c.receive(b, n), fri::Error::kOk);
    ASSERT_EQ(c.answer_due(), i % 2 == 1);
    if (!c.answer_due()) continue;
    std::size_t k = c.answer(nullptr, nullptr, out, sizeof out);
    fri::CommandMessage cm;
    ASSERT_EQ(fri::decode_command(out, k, fri::Version::k27, cm), fri::Error::kOk);
    EXPECT_EQ(cm.header.reflected_sequence_counter, seq);
    EXPECT_EQ(cm.header.sequence_counter, static_cast<std::uint32_t>(answers++));
  }
}

// Auto-detection: a valid 2.7 frame whose content fails (a NaN) is a 2.7 datagram with that
// error, not an undetectable one.
TEST(FriClient, AutoDetectionNamesTheErrorOfAValidFrame) {
  std::mt19937_64 rng(26);
  fri::Client c(fri::VersionMode::kAuto);
  std::uint8_t b[fri::kMaxDatagram];
  fri::MonitoringMessage m = random_monitoring(rng, fri::Version::k27, fri::MONITORING_READY);
  m.monitor_data.measured_joint_position.value[2] = 0.125;
  std::size_t n = fri::encode_monitoring(m, fri::Version::k27, b, sizeof b);
  const double nan = NAN, x = 0.125;
  std::uint8_t* at = std::search(b, b + n, reinterpret_cast<const std::uint8_t*>(&x),
                                 reinterpret_cast<const std::uint8_t*>(&x) + 8);
  ASSERT_NE(at, b + n);
  std::memcpy(at, &nan, 8);
  const std::uint32_t len = static_cast<std::uint32_t>(n - 8), crc = fri::crc32(b + 4, len);
  for (int i = 0; i < 4; ++i) b[4 + len + i] = static_cast<std::uint8_t>(crc >> (8 * i));
  EXPECT_EQ(c.receive(b, n), fri::Error::kNonFinite);
  EXPECT_EQ(c.version(), fri::Version::k27);
}

// ---------------------------------------------------------------- the UDP link (loopback)
namespace {
using mpic_test::send_to;
int udp_socket(std::uint16_t* port) { return mpic_test::loopback_socket(port); }
std::uint16_t bound_port(const fri::Link& l) {
  sockaddr_in a{};
  socklen_t n = sizeof a;
  ::getsockname(l.fd(), reinterpret_cast<sockaddr*>(&a), &n);
  return ntohs(a.sin_port);
}
}  // namespace

TEST(FriLink, LocksOntoThePeerDropsAndCountsOthersWaitsBoundedAndAllocatesNothing) {
  fri::Link link;
  ASSERT_EQ(link.open(INADDR_LOOPBACK, 0), 0);
  const std::uint16_t port = bound_port(link);
  fri::Link other;  // the same port again: the errno of the bind, not a throw
  EXPECT_NE(other.open(INADDR_LOOPBACK, port), 0);
  std::uint16_t pa, pb;
  int a = udp_socket(&pa), b = udp_socket(&pb);
  std::uint8_t buf[64];
  // nothing there: -1 after about the timeout (poll rounds up to 1 ms)
  double t0 = fri::Link::now();
  EXPECT_EQ(link.receive(0.02, buf, sizeof buf), -1);
  double waited = fri::Link::now() - t0;
  EXPECT_GE(waited, 0.019);
  EXPECT_LT(waited, 0.5);
  EXPECT_EQ(link.receive(0.0, buf, sizeof buf), -1);  // no wait
  // before the lock: any source
  send_to(b, port, "bb");
  fri::Endpoint from;
  ASSERT_EQ(link.receive(1.0, buf, sizeof buf, &from), 2);
  EXPECT_EQ(from.port, pb);
  link.lock_peer(fri::Endpoint{INADDR_LOOPBACK, pa});
  std::uint8_t answer[8] = {1, 2, 3};
  Tracker t;
  // two foreign datagrams before the robot's: dropped within the same call, counted once each
  send_to(b, port, "x1");
  send_to(b, port, "x2");
  send_to(a, port, "robot");
  long n = link.receive(1.0, buf, sizeof buf, &from);
  EXPECT_TRUE(link.send(answer, 3));
  EXPECT_EQ(t.count(), 0) << "heap allocations in receive / send";
  ASSERT_EQ(n, 5);
  EXPECT_EQ(std::memcmp(buf, "robot", 5), 0);
  EXPECT_EQ(from.port, pa);
  EXPECT_EQ(link.counters().foreign, 2u);
  ASSERT_EQ(link.foreign_source_count(), 1);
  EXPECT_EQ(link.foreign_source(0).port, pb);
  // only foreign datagrams: never returned, the wait ends at the timeout
  send_to(b, port, "x3");
  EXPECT_EQ(link.receive(0.02, buf, sizeof buf), -1);
  EXPECT_EQ(link.counters().foreign, 3u);
  // the answer reached the locked robot
  char got[8] = {0};
  EXPECT_EQ(::recv(a, got, sizeof got, 0), 3);
  EXPECT_EQ(got[2], 3);
  EXPECT_EQ(link.counters().sent, 1u);
  // host given (IP only): another IP is dropped before the lock
  fri::Link h;
  ASSERT_EQ(h.open(INADDR_LOOPBACK, 0), 0);
  h.set_host(0x7f000002u);  // 127.0.0.2: the sockets above send from 127.0.0.1
  send_to(a, bound_port(h), "no");
  EXPECT_EQ(h.receive(0.02, buf, sizeof buf), -1);
  EXPECT_EQ(h.counters().foreign, 1u);
  ::close(a);
  ::close(b);
}
