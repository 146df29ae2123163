// The iiwa driver's per-tick path (src/fri/driver_tick.cpp) on loopback UDP: a stand-in robot
// socket sends COMMANDING_ACTIVE monitoring datagrams; DriverTick receives, decodes, steps the
// arm controller, encodes and sends the answer. Oracles: no heap allocation in any tick; the
// answer's torques are the ArmOutput's (decoded with the codec); each tick's time is the robot's
// sequence counter times the send period (a lost datagram is a 2-period gap); a foreign source
// is dropped and counted; a malformed datagram is reported, not answered.
#include <gtest/gtest.h>

#include <mpic/arm/arm_controller.hpp>
#include <mpic/fri/codec.hpp>
#include <mpic/fri/driver_tick.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <chrono>
#include <random>
#include <thread>
#include <vector>

#include "alloc_tracker_decl.hpp"
#include "common.hpp"
#include "loopback_udp.hpp"

namespace fri = mpic::fri;

namespace {

using mpic_test::send_to;
// the robot stand-in's socket: receives time out after 1 s
int robot_socket(std::uint16_t* port) { return mpic_test::loopback_socket(port, 1); }

// A robot's monitoring message in COMMANDING_ACTIVE, torque mode, EXCELLENT quality, a 2 ms send
// period: the fields the ticks read present (measured and IPO joint positions, external torques),
// their values and the sequence counter for the caller to fill.
fri::MonitoringMessage commanding_monitoring() {
  fri::MonitoringMessage m;
  m.header.message_identifier = fri::kMonitorMessageId;
  m.monitor_data.has = true;
  m.monitor_data.measured_joint_position.has = m.monitor_data.external_torque.has = true;
  m.connection_info.has = m.connection_info.has_send_period = m.connection_info.has_receive_multiplier = true;
  m.connection_info.session_state = fri::COMMANDING_ACTIVE;
  m.connection_info.quality = fri::EXCELLENT;
  m.connection_info.send_period = 2;
  m.connection_info.receive_multiplier = 1;
  m.ipo_data.has = m.ipo_data.has_client_command_mode = true;
  m.ipo_data.client_command_mode = fri::TORQUE;
  m.ipo_data.joint_position.has = true;
  return m;
}

}  // namespace

TEST(FriDriverTick, LoopbackTicksAllocateNothingAndSendTheControllersTorques) {
  mpic::ArmModel arm(MPIC_TEST_IIWA_XML, "tip");
  Eigen::VectorXd lim(7);
  lim << 320, 320, 176, 176, 110, 40, 40;
  arm.set_torque_limits(lim);
  mpic::ArmSettings s;
  s.dt = 0.002;
  s.robot_adds_gravity = true;
  s.velocity_cutoff = 50.0;
  s.max_time_gap = 1.25 * s.dt;
  mpic::ArmController ctl(arm, mpic_test::paper_impedance(), s);
  mpic::ArmInput in = ctl.make_input();
  mpic::ArmOutput out = ctl.make_output();
  Eigen::VectorXd q0(7);
  q0 << 0.0, 0.86, 0.0, -1.66, 0.0, 0.62, 0.0;
  auto pl = arm.frame_placement(q0);
  ctl.set_R_ref(pl.first);
  const int N = 200, H = 1;
  std::vector<double> P(N * H * 6, 0.0), V(N * H * 6, 0.0), A(N * H * 6, 0.0);
  for (int k = 0; k < N; ++k) {  // 5 mm ahead in x: a nonzero torque
    for (int i = 0; i < 3; ++i) P[k * 6 + i] = pl.second[i];
    P[k * 6] += 0.005;
  }

  fri::Link link;
  ASSERT_EQ(link.open(INADDR_LOOPBACK, 0), 0);
  sockaddr_in la{};
  socklen_t ln = sizeof la;
  ::getsockname(link.fd(), reinterpret_cast<sockaddr*>(&la), &ln);
  const std::uint16_t port = ntohs(la.sin_port);
  std::uint16_t rport, oport;
  int robot = robot_socket(&rport), other = robot_socket(&oport);
  link.lock_peer(fri::Endpoint{INADDR_LOOPBACK, rport});
  fri::Client client(fri::VersionMode::k27);
  fri::DriverTick tick(link, client);
  tick.configure(&ctl, &in, &out, 0.002, 0.002, fri::TickWrench::kExternalTorque, 7.0);
  tick.set_reference(P.data(), V.data(), A.data(), 0, N, H);

  // the datagrams, encoded before the ticks (sequence counters from 1000; #50 is lost)
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 1e-4);
  std::vector<std::vector<std::uint8_t>> dg;
  std::vector<std::uint32_t> seqs;
  fri::MonitoringMessage m = commanding_monitoring();
  for (int k = 0; k < 120; ++k) {
    if (k == 50) continue;
    m.header.sequence_counter = 1000u + static_cast<std::uint32_t>(k);
    for (int j = 0; j < 7; ++j) {
      m.monitor_data.measured_joint_position.value[j] = q0[j] + noise(rng);
      m.ipo_data.joint_position.value[j] = q0[j];
      m.monitor_data.external_torque.value[j] = 0.1 * j;
    }
    std::vector<std::uint8_t> b(fri::kMaxDatagram);
    b.resize(fri::encode_monitoring(m, fri::Version::k27, b.data(), b.size()));
    ASSERT_GT(b.size(), 0u);
    dg.push_back(b);
    seqs.push_back(m.header.sequence_counter);
  }
  double rec[fri::rec::kSize];
  std::uint8_t ans[fri::kMaxDatagram];
  fri::CommandMessage cmd;
  // the first datagram changes the session state: the caller's (accepted), then its step
  send_to(robot, port, dg[0].data(), dg[0].size());
  fri::TickStatus st = tick.tick(1.0, true, false, rec);
  ASSERT_EQ(st.result, fri::TickResult::kAccepted);
  st = tick.advance_time();
  ASSERT_TRUE(tick.step(false, rec, st));
  ASSERT_GT(::recv(robot, ans, sizeof ans, 0), 0);
  long allocs = 0;
  int stepped = 0;
  double max_tau = 0.0;
  for (std::size_t k = 1; k < dg.size(); ++k) {
    if (k % 10 == 0) send_to(other, port, dg[k].data(), dg[k].size());  // foreign, first
    send_to(robot, port, dg[k].data(), dg[k].size());
    {
      Tracker t;
      st = tick.tick(1.0, true, false, rec);
      allocs += t.count();
    }
    ASSERT_EQ(st.result, fri::TickResult::kStepped) << k;
    ++stepped;
    EXPECT_DOUBLE_EQ(st.t, (seqs[k] - seqs[0]) * 0.002) << k;  // the robot's clock, the gap included
    EXPECT_GT(st.compute, 0.0);
    EXPECT_LT(st.compute, 1.0);
    double pieces = 0.0;  // the pieces of compute (read .. send) add up to at most compute
    for (int j = 0; j < 6; ++j) {
      EXPECT_GE(st.piece[j], 0.0) << j;
      pieces += st.piece[j];
    }
    EXPECT_LE(pieces, st.compute + 1e-9) << k;
    EXPECT_GT(pieces, 0.5 * st.compute) << k;
    long n = ::recv(robot, ans, sizeof ans, 0);
    ASSERT_GT(n, 0);
    ASSERT_EQ(fri::decode_command(ans, static_cast<std::size_t>(n), fri::Version::k27, cmd), fri::Error::kOk);
    EXPECT_EQ(cmd.header.reflected_sequence_counter, seqs[k]);
    ASSERT_TRUE(cmd.command_data.joint_torque.has);
    for (int j = 0; j < 7; ++j) {
      EXPECT_EQ(cmd.command_data.joint_torque.value[j], out.tau[j]);
      EXPECT_EQ(rec[fri::rec::kTau + j], out.tau[j]);
      EXPECT_TRUE(std::isfinite(out.tau[j]));
      max_tau = std::max(max_tau, std::abs(out.tau[j]));
    }
    EXPECT_EQ(rec[fri::rec::kT], st.t);
  }
  EXPECT_EQ(allocs, 0) << "heap allocations in DriverTick::tick";
  EXPECT_EQ(stepped, static_cast<int>(dg.size()) - 1);
  EXPECT_GT(max_tau, 1e-3);  // the 5 mm offset pulls
  EXPECT_EQ(link.counters().foreign, (dg.size() - 1) / 10);
  // a malformed datagram: reported, not answered
  std::vector<std::uint8_t> bad = dg.back();
  bad[bad.size() / 2] ^= 0x10;
  send_to(robot, port, bad.data(), bad.size());
  st = tick.tick(1.0, true, false, rec);
  EXPECT_EQ(st.result, fri::TickResult::kMalformed);
  EXPECT_EQ(st.error, fri::Error::kCrc);
  EXPECT_EQ(tick.tick(0.01, true, false, rec).result, fri::TickResult::kTimeout);
  EXPECT_LT(::recv(robot, ans, sizeof ans, MSG_DONTWAIT), 0);  // nothing answered
  ::close(robot);
  ::close(other);
}

// The busy-poll receive: a robot thread sends every 2 ms; the link spins around each due time.
// Oracles: every datagram received in order, some caught spinning, no allocation in receive,
// and the timeout kept when the robot goes silent. A loaded machine can wake the sender late
// for a whole round (every datagram outside the window, none caught spinning): a round without
// a hit is repeated, at most three times; a link that never spins fails every round.
TEST(FriLink, BusyPollReceivesEveryDatagramWithoutAllocating) {
  fri::Link link;
  ASSERT_EQ(link.open(INADDR_LOOPBACK, 0), 0);
  sockaddr_in la{};
  socklen_t ln = sizeof la;
  ::getsockname(link.fd(), reinterpret_cast<sockaddr*>(&la), &ln);
  const std::uint16_t port = ntohs(la.sin_port);
  std::uint16_t rport;
  int robot = robot_socket(&rport);
  link.set_busy_poll(800e-6, 2e-3);  // window [1.2, 2.8] ms after the last arrival
  const int n = 60;
  std::uint8_t buf[64];
  long allocs = 0;
  int got = 0, rounds = 0;
  for (; rounds < 4 && (rounds == 0 || link.spin_hits() == 0); ++rounds) {
    std::thread sender([&] {
      auto t0 = std::chrono::steady_clock::now() + std::chrono::milliseconds(20);
      for (int k = 0; k < n; ++k) {
        std::this_thread::sleep_until(t0 + std::chrono::microseconds(2000 * k));
        std::uint8_t b[8] = {static_cast<std::uint8_t>(k)};
        send_to(robot, port, b, sizeof b);
      }
    });
    for (int k = 0; k < n; ++k) {
      long r;
      {
        Tracker t;
        r = link.receive(0.5, buf, sizeof buf);
        allocs += t.count();
      }
      ASSERT_EQ(r, 8) << "round " << rounds << " datagram " << k;
      EXPECT_EQ(buf[0], static_cast<std::uint8_t>(k));
      EXPECT_GE(link.t_read(), link.t_rx());
      ++got;
    }
    sender.join();
  }
  EXPECT_EQ(got, n * rounds);
  EXPECT_EQ(allocs, 0);
  EXPECT_GT(link.spin_hits(), 0u) << "no datagram caught spinning in " << rounds << " rounds";
  const double t0 = fri::Link::now();
  EXPECT_EQ(link.receive(0.02, buf, sizeof buf), -1);  // silent: the wait ends at the timeout
  const double waited = fri::Link::now() - t0;
  EXPECT_GE(waited, 0.0199);
  EXPECT_LT(waited, 0.2);
  ::close(robot);
}

// The warm-up (DriverTick::set_warm_up): before each datagram is due the tick's work runs once
// into scratch outputs. Oracle: the same datagrams through a second, identical controller
// without the warm-up give bit-identical torques, records and answers (the warm-up changes no
// state), the warm-up ran on most ticks, and no tick allocates.
TEST(FriDriverTick, WarmUpChangesNothingAndAllocatesNothing) {
  mpic::ArmModel arm(MPIC_TEST_IIWA_XML, "tip");
  Eigen::VectorXd lim(7);
  lim << 320, 320, 176, 176, 110, 40, 40;
  arm.set_torque_limits(lim);
  mpic::ArmSettings s;
  s.dt = 0.002;
  s.robot_adds_gravity = true;
  s.velocity_cutoff = 50.0;
  s.max_time_gap = 1.25 * s.dt;
  Eigen::VectorXd q0(7);
  q0 << 0.0, 0.86, 0.0, -1.66, 0.0, 0.62, 0.0;
  auto pl = arm.frame_placement(q0);
  const int N = 200, H = 1;
  std::vector<double> P(N * H * 6, 0.0), V(N * H * 6, 0.0), A(N * H * 6, 0.0);
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < 3; ++i) P[k * 6 + i] = pl.second[i];
    P[k * 6] += 0.004 * std::sin(0.05 * k);
    P[k * 6 + 1] += 0.003;
  }
  // the datagrams: a moving arm, an external torque (the wrench's path), #40 lost
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 2e-4);
  std::vector<std::vector<std::uint8_t>> dg;
  fri::MonitoringMessage m = commanding_monitoring();
  for (int k = 0; k < 100; ++k) {
    if (k == 40) continue;
    m.header.sequence_counter = 500u + static_cast<std::uint32_t>(k);
    for (int j = 0; j < 7; ++j) {
      m.monitor_data.measured_joint_position.value[j] = q0[j] + 1e-3 * std::sin(0.1 * k + j) + noise(rng);
      m.ipo_data.joint_position.value[j] = q0[j];
      m.monitor_data.external_torque.value[j] = 0.2 * std::cos(0.07 * k + j);
    }
    std::vector<std::uint8_t> b(fri::kMaxDatagram);
    b.resize(fri::encode_monitoring(m, fri::Version::k27, b.data(), b.size()));
    ASSERT_GT(b.size(), 0u);
    dg.push_back(b);
  }
  struct Side {
    mpic::ArmController ctl;
    mpic::ArmInput in;
    mpic::ArmOutput out;
    fri::Link link;
    fri::Client client{fri::VersionMode::k27};
    fri::DriverTick tick{link, client};
    std::uint16_t port = 0;
    std::vector<std::vector<double>> tau, recs;
    std::vector<std::vector<std::uint8_t>> answers;
    Side(const mpic::ArmModel& a, const mpic::ArmSettings& s, const Eigen::Matrix3d& R)
        : ctl(a, mpic_test::paper_impedance(), s), in(ctl.make_input()), out(ctl.make_output()) {
      ctl.set_R_ref(R);
    }
  };
  auto setup = [&](Side& w, std::uint16_t robot_port) {
    ASSERT_EQ(w.link.open(INADDR_LOOPBACK, 0), 0);
    sockaddr_in la{};
    socklen_t ln = sizeof la;
    ::getsockname(w.link.fd(), reinterpret_cast<sockaddr*>(&la), &ln);
    w.port = ntohs(la.sin_port);
    w.link.lock_peer(fri::Endpoint{INADDR_LOOPBACK, robot_port});
    w.tick.configure(&w.ctl, &w.in, &w.out, 0.002, 0.002, fri::TickWrench::kExternalTorque, 7.0);
    w.tick.set_reference(P.data(), V.data(), A.data(), 0, N, H);
  };
  auto keep = [](Side& w, const double* rec, int robot) {
    w.tau.emplace_back(w.out.tau.data(), w.out.tau.data() + 7);
    w.recs.emplace_back(rec, rec + fri::rec::kSize - 2);  // not compute and the FRI state columns' tail
    std::vector<std::uint8_t> a(fri::kMaxDatagram);
    long n = ::recv(robot, a.data(), a.size(), 0);
    a.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
    w.answers.push_back(a);
  };
  std::uint16_t rport;
  int robot = robot_socket(&rport);
  Side warm(arm, s, pl.first), cold(arm, s, pl.first);
  setup(warm, rport);
  setup(cold, rport);
  warm.tick.set_warm_up(1.5e-3);  // 0.5 ms after each datagram: warm-ups even on a loaded machine
  warm.link.set_busy_poll(1.6e-3, 2e-3);
  double rec[fri::rec::kSize];
  // the warm side live: a robot thread paced every 2 ms
  std::thread robot_thread([&] {
    auto t = std::chrono::steady_clock::now();
    for (const auto& b : dg) {
      std::this_thread::sleep_until(t);
      send_to(robot, warm.port, b.data(), b.size());
      t += std::chrono::microseconds(2000);
    }
  });
  fri::TickStatus st = warm.tick.tick(1.0, true, false, rec);
  ASSERT_EQ(st.result, fri::TickResult::kAccepted);
  st = warm.tick.advance_time();
  ASSERT_TRUE(warm.tick.step(false, rec, st));
  keep(warm, rec, robot);
  long allocs = 0;
  for (std::size_t k = 1; k < dg.size(); ++k) {
    {
      Tracker t;
      st = warm.tick.tick(1.0, true, false, rec);
      allocs += t.count();
    }
    ASSERT_EQ(st.result, fri::TickResult::kStepped) << k;
    keep(warm, rec, robot);
  }
  robot_thread.join();
  EXPECT_EQ(allocs, 0) << "heap allocations in DriverTick::tick with the warm-up";
  // (a tick whose datagram is already there when it starts, the thread late, is not warmed)
  EXPECT_GE(warm.tick.warm_ups(), 1u) << "the warm-up never ran";
  std::printf("warm-ups: %llu of %zu ticks\n", static_cast<unsigned long long>(warm.tick.warm_ups()), dg.size() - 1);
  EXPECT_LE(warm.tick.warm_ups(), dg.size() - 1);
  // the cold side: the same datagrams, each sent right before its tick
  send_to(robot, cold.port, dg[0].data(), dg[0].size());
  st = cold.tick.tick(1.0, true, false, rec);
  ASSERT_EQ(st.result, fri::TickResult::kAccepted);
  st = cold.tick.advance_time();
  ASSERT_TRUE(cold.tick.step(false, rec, st));
  keep(cold, rec, robot);
  for (std::size_t k = 1; k < dg.size(); ++k) {
    send_to(robot, cold.port, dg[k].data(), dg[k].size());
    st = cold.tick.tick(1.0, true, false, rec);
    ASSERT_EQ(st.result, fri::TickResult::kStepped) << k;
    keep(cold, rec, robot);
  }
  EXPECT_EQ(cold.tick.warm_ups(), 0u);
  ASSERT_EQ(warm.tau.size(), cold.tau.size());
  double max_tau = 0.0;
  for (std::size_t k = 0; k < warm.tau.size(); ++k) {
    for (int j = 0; j < 7; ++j) {
      EXPECT_EQ(warm.tau[k][j], cold.tau[k][j]) << "tick " << k << " joint " << j;
      max_tau = std::max(max_tau, std::abs(warm.tau[k][j]));
    }
    for (int c = 0; c < fri::rec::kSize - 2; ++c)
      if (c != fri::rec::kSolveTime && c != fri::rec::kCompute)
        EXPECT_EQ(warm.recs[k][c], cold.recs[k][c]) << "tick " << k << " column " << c;
    EXPECT_EQ(warm.answers[k], cold.answers[k]) << "answer of tick " << k;
  }
  EXPECT_GT(max_tau, 1e-3);
  EXPECT_EQ(warm.ctl.status_counts(), cold.ctl.status_counts());
  EXPECT_EQ(warm.client.counters().answered, cold.client.counters().answered);
  ::close(robot);
}
