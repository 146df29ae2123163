// The FRI binding's client session (mpic._core.fri.FriClient).
#include "fri_parts.hpp"

namespace mpic_py {

// A read-only property that is the client's accessor of the same name: a value, or a view of its
// 7 joint values that keeps the FriClient alive.
#define MPIC_CLIENT_RO(name) .def_prop_ro(#name, [](const PyClient& s) { return s.c.name(); })
#define MPIC_CLIENT_ARR7(name) \
  .def_prop_ro(#name, [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.name(), self); })

void bind_fri_client(nb::module_& m) {
  nb::class_<PyClient>(m, "FriClient",
                       "The client session: receive(datagram) -> 'ok' or the error; answer(tau, q) -> the "
                       "datagram to send (b'' when none is due).")
      .def(
          "__init__",
          [](PyClient* self, const std::string& version, const std::string& position) {
            fri::VersionMode vm = fri::VersionMode::kAuto;
            if (version != "auto") vm = static_cast<fri::VersionMode>(static_cast<std::uint8_t>(parse_version(version)));
            fri::PositionCommand pc;
            if (position == "ipo") pc = fri::PositionCommand::kIpo;
            else if (position == "measured") pc = fri::PositionCommand::kMeasured;
            else throw nb::value_error(("position: '" + position + "' (expected 'ipo' or 'measured')").c_str());
            new (self) PyClient(vm, pc);
          },
          "version"_a = "auto", "position"_a = "ipo")
      .def("reset", [](PyClient& s) {
        s.c.reset();
        std::fill(std::begin(s.tau_sent), std::end(s.tau_sent), 0.0);
      })
      .def("receive",
           [](PyClient& s, nb::handle data) {
             View v = view(data);
             return fri::to_string(s.c.receive(v.p, v.n));
           },
           "data"_a)
      .def("answer",
           [](PyClient& s, nb::handle tau, nb::handle q) {
             const double* t = nullptr;
             const double* qq = nullptr;
             In7 ta, qa;
             if (!tau.is_none()) {
               ta = nb::cast<In7>(tau);
               if (ta.shape(0) != 7) throw nb::value_error("tau: expected 7 values");
               t = ta.data();
             }
             if (!q.is_none()) {
               qa = nb::cast<In7>(q);
               if (qa.shape(0) != 7) throw nb::value_error("q: expected 7 values");
               qq = qa.data();
             }
             std::size_t n = s.c.answer(t, qq, s.buf, sizeof s.buf);
             return nb::bytes(reinterpret_cast<const char*>(s.buf), n);
           },
           "tau"_a.none() = nb::none(), "q"_a.none() = nb::none())
      MPIC_CLIENT_RO(answer_due)
      MPIC_CLIENT_RO(session_state)
      MPIC_CLIENT_RO(previous_state)
      MPIC_CLIENT_RO(state_changed)
      MPIC_CLIENT_RO(quality)
      .def_prop_ro("version", [](const PyClient& s) -> nb::object {
        if (!s.c.version_known()) return nb::none();
        return nb::str(version_name(s.c.version()));
      })
      MPIC_CLIENT_RO(version_sure)
      MPIC_CLIENT_RO(sequence_counter)
      MPIC_CLIENT_RO(robot_sequence_counter)
      MPIC_CLIENT_RO(sample_time)
      MPIC_CLIENT_RO(receive_multiplier)
      MPIC_CLIENT_RO(torque_mode)
      .def_prop_ro("last_error", [](const PyClient& s) { return fri::to_string(s.c.last_error()); })
      MPIC_CLIENT_RO(has_measured_position)
      MPIC_CLIENT_RO(has_external_torque)
      .def_prop_ro("measured_position", [](nb::handle self) { return arr7(nb::cast<PyClient&>(self).c.measured_position(), self); },
                   "7 measured joint angles [rad] (a read-only view, updated in place)")
      MPIC_CLIENT_ARR7(ipo_position)
      MPIC_CLIENT_ARR7(external_torque)
      MPIC_CLIENT_ARR7(measured_torque)
      .def_prop_ro("message", [](const PyClient& s) { return monitoring_dict(s.c.message(), s.c.version()); },
                   "the last accepted monitoring message as a dict (allocates: not for the loop)")
      .def_prop_ro("counters", [](const PyClient& s) {
        const auto& k = s.c.counters();
        nb::dict d;
        d["received"] = k.received;
        d["accepted"] = k.accepted;
        d["malformed"] = k.malformed;
        d["answered"] = k.answered;
        d["skipped"] = k.skipped;
        d["state_changes"] = k.state_changes;
        d["missing_ipo"] = k.missing_ipo;
        d["mode_mismatch"] = k.mode_mismatch;
        d["replaced"] = k.torque_replaced;
        d["malformed_in_a_row"] = k.malformed_in_a_row;
        nb::dict e;
        for (int i = 1; i < fri::kErrorCount; ++i)
          if (k.by_error[i]) e[fri::to_string(static_cast<fri::Error>(i))] = k.by_error[i];
        d["errors"] = e;
        return d;
      });
}

#undef MPIC_CLIENT_RO
#undef MPIC_CLIENT_ARR7

}  // namespace mpic_py
