// The FRI binding's COMMANDING_ACTIVE tick with the arm controller: on the Python path
// (wrench_from_joint_torque, active_step) and in C++ (FriLink.configure / tick / step ...).
#include "fri_parts.hpp"

#ifdef MPIC_WITH_ARM

namespace mpic_py {

namespace {

// (H, 6) reference rows into m; false (m untouched) for another shape
bool copy_rows(nb::handle h, mpic::RowMatrixXd& m) {
  Rows r;
  if (!nb::try_cast(h, r, false) || r.shape(0) != static_cast<size_t>(m.rows()) || r.shape(1) != 6) return false;
  std::memcpy(m.data(), r.data(), sizeof(double) * 6 * m.rows());
  return true;
}

}  // namespace

void bind_fri_arm_step(nb::module_& m) {
  m.def(
      "wrench_from_joint_torque",
      [](PyArmController& c, In7 tau_ext, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> out) {
        // f = -(J J^T + 1e-9 I)^-1 J tau_ext with J of the controller's last step: the damped
        // (J^T)^+ of a joint torque from the environment; no allocation (fixed-size Eigen)
        if (tau_ext.shape(0) != 7 || out.shape(0) != 6 || c.ctrl.dof() != 7)
          throw nb::value_error("wrench_from_joint_torque: tau_ext (7,), out (6,), a 7-joint controller");
        const mpic::Matrix6Xd& J = c.ctrl.dynamics().J;
        Eigen::Map<const Eigen::Matrix<double, 7, 1>> t(tau_ext.data());
        Eigen::Map<Eigen::Matrix<double, 6, 1>> f(out.data());
        bool finite = true;
        for (int i = 0; i < 7; ++i) finite = finite && std::isfinite(t[i]);
        if (J.cols() != 7 || !finite || !J.allFinite()) {
          f.setZero();
          return false;
        }
        Eigen::Matrix<double, 6, 6> A = J * J.transpose();
        A.diagonal().array() += 1e-9;
        Eigen::Matrix<double, 6, 1> b = J * t;
        f = -A.ldlt().solve(b);
        if (!f.allFinite()) f.setZero();
        return true;
      },
      "arm_controller"_a, "tau_ext"_a, "out"_a,
      "The FRI fallback wrench: out = -(J^T)^+ tau_ext (the wrench the ee exerts on the environment when "
      "tau_ext = J^T F is the environment's torque on the joints), J of the arm controller's last step. "
      "False (out = 0) for non-finite input or no step yet. No allocation.");
  m.def(
      "active_step",
      [](PyClient& c, PyArmController& a, double t, nb::handle p_ref, nb::handle v_ref, nb::handle a_ref,
         bool brake, nb::handle wrench, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> f_out) {
        // One COMMANDING_ACTIVE tick in C++ after FriClient.receive: the measured q, the wrench
        // (None: -(J^T)^+ externalTorque with J of the last step; else the 6 values given), the
        // ArmController step (q' estimated by the controller's filter), the answer with its
        // torques. Returns (datagram, ArmOutput); f_out receives the wrench used.
        if (c.c.session_state() != fri::COMMANDING_ACTIVE || !c.c.answer_due() || a.ctrl.dof() != 7 ||
            f_out.shape(0) != 6)
          throw nb::value_error("active_step: needs an answer due in COMMANDING_ACTIVE, a 7-joint controller, f_out (6,)");
        mpic::ArmInput& in = a.in;
        in.t = t;
        std::memcpy(in.q.data(), c.c.measured_position(), sizeof(double) * 7);
        in.dq.setZero();
        Eigen::Map<Eigen::Matrix<double, 6, 1>> f(f_out.data());
        bool ok = true;
        if (wrench.is_none()) {
          const mpic::Matrix6Xd& J = a.ctrl.dynamics().J;
          Eigen::Map<const Eigen::Matrix<double, 7, 1>> te(c.c.external_torque());
          if (J.cols() == 7 && J.allFinite()) {
            Eigen::Matrix<double, 6, 6> M = J * J.transpose();
            M.diagonal().array() += 1e-9;
            f = -M.ldlt().solve(J * te);
            if (!f.allFinite()) f.setZero();
          } else {
            f.setZero();
          }
        } else {
          In7 w;
          ok = nb::try_cast(wrench, w, false) && w.shape(0) == 6;
          if (ok) std::memcpy(f.data(), w.data(), sizeof(double) * 6); else f.setZero();
        }
        in.wrench = f;
        in.use_wrench_ff = false;
        ok = copy_rows(p_ref, in.p_ref) && copy_rows(v_ref, in.v_ref) && copy_rows(a_ref, in.a_ref) && ok;
        in.use_tau_last = true;
        std::memcpy(in.tau_last.data(), c.tau_sent, sizeof c.tau_sent);
        in.use_dynamics = false;
        in.use_u_command = false;
        in.brake = brake;
        in.malformed = !ok;
        a.ctrl.step(in, a.out);
        std::size_t n = c.c.answer(a.out.tau.data(), nullptr, c.buf, sizeof c.buf);
        std::memcpy(c.tau_sent, a.out.tau.data(), sizeof c.tau_sent);
        return nb::make_tuple(nb::bytes(reinterpret_cast<const char*>(c.buf), n), a.out);
      },
      "client"_a, "arm_controller"_a, "t"_a, "p_ref"_a, "v_ref"_a, "a_ref"_a, "brake"_a, "wrench"_a.none(),
      "f_out"_a);
}

void bind_fri_link_tick(nb::class_<PyLink>& link) {
  link.def("set_warm_up",
           [](PyLink& s, double lead) {
             if (!(lead >= 0) || !(lead < 1.0)) throw nb::value_error("set_warm_up: lead must be in [0, 1) [s]");
             if (!s.tick) throw nb::value_error("set_warm_up: configure() the link's tick first");
             s.tick->set_warm_up(lead);
           },
           "lead"_a, "Warm-up: lead [s] before the next datagram's due time at which tick() runs the tick's work "
           "once on the last datagram into scratch outputs (nothing sent, no state changed); 0: off.")
      .def_prop_ro("warm_ups", [](const PyLink& s) { return s.tick ? s.tick->warm_ups() : std::uint64_t{0}; }, "warm-ups run");
  link
      .def("configure",
           [](PyLink& s, nb::object arm, double period, double dt, const std::string& wrench, double status_brake) {
             auto& a = nb::cast<PyArmController&>(arm);
             if (a.ctrl.dof() != 7) throw nb::value_error("configure: a 7-joint arm controller");
             if (!(period > 0) || !(dt > 0)) throw nb::value_error("configure: period and dt must be > 0 [s]");
             fri::TickWrench w;
             if (wrench == "torque") w = fri::TickWrench::kExternalTorque;
             else if (wrench == "none") w = fri::TickWrench::kNone;
             else throw nb::value_error(("wrench: '" + wrench + "' (expected 'torque' or 'none')").c_str());
             s.arm_obj = arm;
             s.tick->configure(&a.ctrl, &a.in, &a.out, period, dt, w, status_brake);
           },
           "arm_controller"_a, "period"_a, "dt"_a, "wrench"_a, "status_brake"_a)
      .def("start_commanding", [](PyLink& s) { s.tick->start_commanding(); })
      .def("set_reference",
           [](PyLink& s, nb::object P, nb::object V, nb::object A, long k0) {
             using R3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
             R3 p = nb::cast<R3>(P), v = nb::cast<R3>(V), a = nb::cast<R3>(A);
             if (p.shape(2) != 6 || v.shape(0) != p.shape(0) || a.shape(0) != p.shape(0) || v.shape(1) != p.shape(1) ||
                 a.shape(1) != p.shape(1) || v.shape(2) != 6 || a.shape(2) != 6)
               throw nb::value_error("set_reference: P, V, A each (count, H, 6)");
             s.P = P;
             s.V = V;
             s.A = A;
             s.tick->set_reference(p.data(), v.data(), a.data(), k0, static_cast<long>(p.shape(0)),
                                   static_cast<int>(p.shape(1)));
           },
           "P"_a, "V"_a, "A"_a, "k0"_a, "Reference rows of ticks k0.. (each (count, H, 6), kept alive here).")
      .def("covers", [](const PyLink& s, long k) { return s.tick->covers(k); })
      .def("tick",
           [](PyLink& s, double timeout, bool armed, bool brake) {
             {
               nb::gil_scoped_release nogil;
               if (s.prof_n < s.prof_cap) {
                 // profiled: this thread's page faults and preemptions over the tick (the wait included)
                 rusage r0, r1;
                 getrusage(RUSAGE_THREAD, &r0);
                 s.status = s.tick->tick(timeout, armed, brake, s.rec);
                 getrusage(RUSAGE_THREAD, &r1);
                 if (s.status.result == fri::TickResult::kStepped) {
                   double* row = s.prof.get() + s.prof_n++ * PyLink::kProfileCols;
                   row[0] = s.status.compute;
                   for (int k = 0; k < 7; ++k) row[1 + k] = s.status.piece[k];
                   row[8] = static_cast<double>((r1.ru_minflt - r0.ru_minflt) + (r1.ru_majflt - r0.ru_majflt));
                   row[9] = static_cast<double>(r1.ru_nivcsw - r0.ru_nivcsw);
                 }
               } else {
                 s.status = s.tick->tick(timeout, armed, brake, s.rec);
               }
             }
             return static_cast<int>(s.status.result);
           },
           "timeout"_a, "armed"_a, "brake"_a,
           "One tick: 0 timeout, 1 malformed (error), 2 accepted (the caller handles it), 3 stepped "
           "(answered, record filled), 4 the tick's reference rows are missing (t, tick advanced: "
           "set_reference, then step).")
      .def("advance_time",
           [](PyLink& s) {
             s.status = s.tick->advance_time();
             return nb::make_tuple(s.status.t, s.status.tick);
           })
      .def("step",
           [](PyLink& s, bool brake) {
             bool ok;
             {
               nb::gil_scoped_release nogil;
               ok = s.tick->step(brake, s.rec, s.status);
             }
             return ok;
           },
           "brake"_a, "Step, answer and send the current datagram (after tick() returned 4 or advance_time()).")
      .def("record_step",
           [](PyLink& s, nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu> f, double compute) {
             if (f.shape(0) != 6) throw nb::value_error("record_step: f (6,)");
             s.tick->record(f.data(), compute, s.rec);
           },
           "f"_a, "compute"_a, "Record a step made on the caller's path (the arm controller's last output).")
      .def("profile",
           [](PyLink& s, long n) {
             if (n < 0) throw nb::value_error("profile: n >= 0");
             s.prof.reset(n ? new double[static_cast<std::size_t>(n) * PyLink::kProfileCols]() : nullptr);
             s.prof_cap = n;
             s.prof_n = 0;
           },
           "n"_a,
           "Profile the next n ticks stepped in C++ (tick()): set up here, read with profile_data. 0: off.")
      .def_prop_ro("profile_data", [](nb::handle self) {
        PyLink& s = nb::cast<PyLink&>(self);
        size_t shape[2] = {static_cast<size_t>(s.prof_n), static_cast<size_t>(PyLink::kProfileCols)};
        return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<2>>(s.prof.get(), 2, shape, self));
      }, "(ticks, 10) of the profiled ticks: compute, its pieces (read, decode, wrench+reference, step, encode, "
         "send, record) [s], this thread's page faults and involuntary context switches over the tick")
      .def_prop_ro("t", [](const PyLink& s) { return s.status.t; })
      .def_prop_ro("tick_index", [](const PyLink& s) { return s.status.tick; })
      .def_prop_ro("compute", [](const PyLink& s) { return s.status.compute; })
      .def_prop_ro("error", [](const PyLink& s) { return fri::to_string(s.status.error); })
      .def_prop_ro("tau_sent", [](nb::handle self) {
        return arr7(nb::cast<PyLink&>(self).tick->tau_sent(), self);
      }, "the last torques sent (the rate limit's reference), a view");
}

}  // namespace mpic_py

#endif  // MPIC_WITH_ARM
