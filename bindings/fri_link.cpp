// The FRI binding's UDP link (mpic._core.fri.FriLink) and the record layout (RECORD).
#include "fri_parts.hpp"

namespace mpic_py {

namespace {

std::uint32_t parse_ip(const std::string& s, const char* what) {
  in_addr a{};
  if (inet_pton(AF_INET, s.c_str(), &a) != 1)
    throw nb::value_error((std::string(what) + "=" + s + ": not an IPv4 address").c_str());
  return ntohl(a.s_addr);
}
std::string ip_text(std::uint32_t ip) {
  in_addr a{};
  a.s_addr = htonl(ip);
  char b[INET_ADDRSTRLEN] = {0};
  inet_ntop(AF_INET, &a, b, sizeof b);
  return b;
}

}  // namespace

void bind_fri_link(nb::module_& m) {
  nb::class_<PyLink> link(m, "FriLink",
                     "The FRI UDP link in C++: a socket opened and bound at setup, one robot datagram per "
                     "tick() with a bounded wait, the robot's address locked, foreign datagrams dropped "
                     "and counted; with the arm controller (configure) the whole COMMANDING_ACTIVE tick "
                     "(receive -> decode -> step -> encode -> send) in one call, no allocation.");
  link
      .def(
          "__init__",
          [](PyLink* self, nb::object client, const std::string& bind, int port) {
            if (port < 0 || port > 65535) throw nb::value_error("port: expected 0..65535");
            std::uint32_t ip = parse_ip(bind, "bind");
            if (!nb::isinstance<PyClient>(client)) throw nb::type_error("client: expected a FriClient");
            new (self) PyLink(client);
            int e = self->link.open(ip, static_cast<std::uint16_t>(port));
            if (e) {
              self->~PyLink();
              throw std::runtime_error("cannot bind UDP " + bind + ":" + std::to_string(port) + ": " +
                                       std::strerror(e));
            }
          },
          "client"_a, "bind"_a, "port"_a)
      .def("close", [](PyLink& s) { s.link.close(); })
      .def("set_host", [](PyLink& s, const std::string& ip) { s.link.set_host(parse_ip(ip, "host")); }, "ip"_a,
           "Receive only this IPv4 address (any port) until lock_peer().")
      .def("lock_peer",
           [](PyLink& s, const std::string& ip, int port) {
             s.link.lock_peer(fri::Endpoint{parse_ip(ip, "peer"), static_cast<std::uint16_t>(port)});
           },
           "ip"_a, "port"_a, "From now on receive only this source and answer it.")
      .def_prop_ro("peer", [](const PyLink& s) -> nb::object {
        if (!s.link.locked()) return nb::none();
        return nb::make_tuple(ip_text(s.link.peer().ip), s.link.peer().port);
      })
      .def_prop_ro("last_source", [](const PyLink& s) {
        return nb::make_tuple(ip_text(s.link.last_source().ip), s.link.last_source().port);
      })
      .def_prop_ro("local_port", [](const PyLink& s) {
        sockaddr_in a{};
        socklen_t n = sizeof a;
        if (s.link.fd() < 0 || getsockname(s.link.fd(), reinterpret_cast<sockaddr*>(&a), &n) != 0) return 0;
        return static_cast<int>(ntohs(a.sin_port));
      })
      .def("receive",
           [](PyLink& s, double timeout) -> nb::object {
             // setup / non-commanding path: one datagram given to the client; None on timeout
             long n;
             std::uint8_t big[2048];
             {
               nb::gil_scoped_release nogil;
               n = s.link.receive(timeout, big, sizeof big);
             }
             if (n < 0) return nb::none();
             return nb::str(fri::to_string(s.client->c.receive(big, static_cast<std::size_t>(n))));
           },
           "timeout"_a, "The next datagram from the robot (bounded wait [s]) given to the client: 'ok', the "
           "error text of a malformed one, or None on timeout.")
      .def("send",
           [](PyLink& s, nb::handle data) {
             View v = view(data);
             return v.n ? s.link.send(v.p, v.n) : false;
           },
           "data"_a, "Send to the locked robot; False (counted) on error.")
      .def("set_busy_poll",
           [](PyLink& s, double spin, double period) {
             if (!(spin >= 0) || !(period >= 0) || (spin > 0 && spin > period))
               throw nb::value_error("set_busy_poll: spin must be >= 0 and at most the period [s]");
             s.link.set_busy_poll(spin, period);
           },
           "spin"_a, "period"_a,
           "Busy-poll receive: spin [s] on the socket around the next datagram's due time (the last one's "
           "arrival + period [s]) instead of sleeping; 0: off.")
      .def_prop_ro("spin_hits", [](const PyLink& s) { return s.link.spin_hits(); },
                   "datagrams caught by the busy-poll spin")
      .def_prop_ro("busy_poll", [](const PyLink& s) { return s.link.busy_poll(); }, "the busy-poll spin [s] (0: off)")
      .def_prop_ro("t_rx", [](const PyLink& s) { return s.link.t_rx(); },
                   "when the last datagram was there [s, time.perf_counter's clock]")
      .def_prop_ro("counters", [](const PyLink& s) {
        const auto& k = s.link.counters();
        nb::dict d;
        d["received"] = k.received;
        d["foreign"] = k.foreign;
        d["sent"] = k.sent;
        d["send_errors"] = k.send_errors;
        d["recv_errors"] = k.recv_errors;
        d["last_send_error"] = k.last_send_errno ? std::string(std::strerror(k.last_send_errno)) : std::string();
        return d;
      })
      .def_prop_ro("foreign_sources", [](const PyLink& s) {
        nb::list l;
        for (int i = 0; i < s.link.foreign_source_count(); ++i)
          l.append(ip_text(s.link.foreign_source(i).ip) + ":" + std::to_string(s.link.foreign_source(i).port));
        return l;
      })
      .def_prop_ro("record", [](nb::handle self) {
        size_t shape[1] = {64};
        return nb::cast(nb::ndarray<nb::numpy, double, nb::shape<64>>(nb::cast<PyLink&>(self).rec, 1, shape, self));
      }, "the record of the last stepped tick (64 values, a view updated in place; layout: RECORD)");
#ifdef MPIC_WITH_ARM
  bind_fri_link_tick(link);
#endif
  {
    nb::dict r;
#ifdef MPIC_WITH_ARM
    namespace rc = fri::rec;
    r["t"] = rc::kT; r["p"] = rc::kPos; r["v"] = rc::kVel; r["a"] = rc::kAcc; r["u"] = rc::kU; r["f"] = rc::kF;
    r["p_ref"] = rc::kPRef; r["v_ref"] = rc::kVRef; r["a_ref"] = rc::kARef; r["status"] = rc::kStatus;
    r["slack"] = rc::kSlack; r["solve_time"] = rc::kSolveTime; r["rot"] = rc::kRot; r["q"] = rc::kQ;
    r["dq"] = rc::kDq; r["tau"] = rc::kTau; r["compute"] = rc::kCompute; r["state"] = rc::kState;
    r["quality"] = rc::kQuality;
#endif
    m.attr("RECORD") = r;
  }
}

}  // namespace mpic_py
