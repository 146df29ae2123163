// Python binding of the compiled simulation tick (src/sim): the explicit tool friction, the
// sensor model and the loop. mpic.sim sets them up (python/mpic/sim/contact.py, sensors.py,
// simulation.py); the MuJoCo model and data are the `mujoco` package's, by address.
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "../src/sim/sim_loop.hpp"
#include "common.hpp"
#include "py_arm.hpp"

#include <cstdint>
#include <stdexcept>

namespace mpic_py {

namespace {

using mpic::sim::MujocoApi;

const mjModel* model_ptr(nb::handle m) { return reinterpret_cast<const mjModel*>(nb::cast<std::uintptr_t>(m.attr("_address"))); }
mjData* data_ptr(nb::handle d) { return reinterpret_cast<mjData*>(nb::cast<std::uintptr_t>(d.attr("_address"))); }

mpic::Vector6d vec6(nb::handle h, const char* name) {
  nb::object keep;
  Arr a = as_array(h, keep, name);
  if (a.ndim() != 1 || a.shape(0) != 6) throw nb::value_error((std::string(name) + ": expected 6 values").c_str());
  mpic::Vector6d v;
  for (int j = 0; j < 6; ++j) v[j] = a.data()[j];
  return v;
}

struct PyFriction {
  nb::object model;
  const MujocoApi* api;
  mpic::sim::CoulombFriction fr;
  PyFriction(const std::string& lib, nb::object m, double vs)
      : model(m), api(&MujocoApi::load(lib)), fr(model_ptr(m), vs) {}
};

struct PySensors {
  nb::object model, arm_obj;
  const MujocoApi* api;
  PyArmController* arm;
  mpic::sim::SimSensors s;
  mpic::sim::Packet pk;
  PySensors(const std::string& lib, nb::object m, nb::object arm_o, const mpic::sim::SensorSettings& st)
      : model(m), arm_obj(arm_o), api(&MujocoApi::load(lib)), arm(nb::cast<PyArmController*>(arm_o)),
        s(st, &arm->ctrl, api) {
    const mjModel* mm = model_ptr(m);
    for (std::size_t i = 0; i < st.qpos_address.size(); ++i)
      if (st.qpos_address[i] < 0 || st.qpos_address[i] >= mm->nq)
        throw nb::value_error(("qpos_address[" + std::to_string(i) + "]: not in the model's qpos").c_str());
    if (st.sensordata_address < 0 || st.sensordata_address + 6 > mm->nsensordata)
      throw nb::value_error("sensordata_address: the model has no 6 sensor values there");
    pk.q = Eigen::VectorXd::Zero(s.dof());
  }
};

nb::tuple measurement(const mpic::sim::Measurement& m) {
  return nb::make_tuple(Eigen::VectorXd(m.q), Eigen::VectorXd(m.dq), Eigen::VectorXd(m.f), Eigen::VectorXd(m.f_ff),
                        Eigen::VectorXd(m.wrench_raw), m.stamp, m.seq, m.stale, m.age, m.ft_age, m.flags);
}

struct PyLoop {
  nb::object model, data, arm_obj, sensors_obj, friction_obj;
  PyArmController* arm;
  PySensors* sensors;
  mjData* d;
  mpic::sim::SimLoop loop;
  Eigen::Matrix<double, 6, 1> u;
  PyLoop(const mpic::sim::LoopSettings& st, nb::object arm_o, nb::object sens_o, nb::object fric_o, nb::object m,
         nb::object dd)
      : model(m), data(dd), arm_obj(arm_o), sensors_obj(sens_o), friction_obj(fric_o),
        arm(nb::cast<PyArmController*>(arm_o)), sensors(nb::cast<PySensors*>(sens_o)), d(data_ptr(dd)),
        loop(st, &arm->ctrl, &arm->in, &arm->out, &sensors->s,
             fric_o.is_none() ? nullptr : &nb::cast<PyFriction*>(fric_o)->fr, sensors->api, model_ptr(m), d) {
    if (sensors->arm != arm) throw nb::value_error("sensors: made for another arm controller");
    if (sensors->model.ptr() != m.ptr()) throw nb::value_error("sensors: made for another model");
  }
};

/// (rows, H, 6) float64 C-contiguous reference block, or raise.
using Ref3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;
using Ref2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Rows = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Flags = nb::ndarray<std::int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

void check_ref2(const Ref2& r, int H, const char* name) {
  if (r.shape(0) != static_cast<std::size_t>(H) || r.shape(1) != 6)
    throw nb::value_error((std::string(name) + ": expected shape (" + std::to_string(H) + ", 6)").c_str());
}

}  // namespace

void bind_sim(nb::module_& mod) {
  nb::module_ sm = mod.def_submodule("sim", "The compiled simulation tick (mpic.sim sets it up).");
  sm.def("header_version", &mpic::sim::header_version, "mjVERSION_HEADER of the MuJoCo headers of this build.");
  sm.def(
      "load_mujoco", [](const std::string& lib) { return MujocoApi::load(lib).version(); }, "path"_a,
      "Resolve mj_step / mj_forward in the MuJoCo library at path (the `mujoco` package's); returns its version. "
      "Raises RuntimeError when it is not the version of this build's headers.");

  nb::enum_<mpic::sim::SimFlag>(sm, "SimFlag", nb::is_arithmetic(), "Bits of the simulation's flags column.")
      .value("NONE", mpic::sim::kSimFlagNone)
      .value("FT_NONFINITE", mpic::sim::kSimFlagFtNonFinite)
      .value("FT_JUMP", mpic::sim::kSimFlagFtJump)
      .value("STALE", mpic::sim::kSimFlagStale)
      .value("Q_INVALID", mpic::sim::kSimFlagQInvalid)
      .value("TIME_GAP", mpic::sim::kSimFlagTimeGap)
      .value("FT_TIMEOUT", mpic::sim::kSimFlagFtTimeout)
      .value("BRAKE", mpic::sim::kSimFlagBrake)
      .value("CMD_NONFINITE", mpic::sim::kSimFlagCmdNonFinite)
      .value("TAU_NONFINITE", mpic::sim::kSimFlagTauNonFinite)
      .value("TAU_SATURATED", mpic::sim::kSimFlagTauSaturated)
      .value("JOINT_LIMIT", mpic::sim::kSimFlagJointLimit)
      .value("JOINT_VELOCITY", mpic::sim::kSimFlagJointVelocity)
      .value("SINGULAR", mpic::sim::kSimFlagSingular)
      .value("COLLISION", mpic::sim::kSimFlagCollision)
      .value("MODEL_MISMATCH", mpic::sim::kSimFlagModelMismatch);

  nb::class_<PyFriction>(sm, "CoulombFriction", "The explicit tool friction (see mpic.sim.contact).")
      .def(nb::init<const std::string&, nb::object, double>(), "library"_a, "model"_a, "slip_speed"_a)
      .def("apply", [](PyFriction& f, nb::handle d) { f.fr.apply(model_ptr(f.model), data_ptr(d)); }, "data"_a)
      .def("reset", [](PyFriction& f, nb::handle d) { f.fr.reset(data_ptr(d)); }, "data"_a)
      .def_prop_ro("slip_speed", [](const PyFriction& f) { return f.fr.slip_speed(); })
      .def_prop_ro("last_force", [](const PyFriction& f) {
        const auto& t = f.fr.last_force();
        return nb::make_tuple(t[0], t[1], t[2]);
      });

  nb::class_<mpic::sim::SensorSettings>(sm, "SensorSettings")
      .def(nb::init<>())
      .def_rw("qpos_address", &mpic::sim::SensorSettings::qpos_address)
      .def_rw("sensordata_address", &mpic::sim::SensorSettings::sensordata_address)
      .def_rw("dt", &mpic::sim::SensorSettings::dt)
      .def_rw("velocity_alpha", &mpic::sim::SensorSettings::velocity_alpha)
      .def_rw("resolution", &mpic::sim::SensorSettings::resolution)
      .def_rw("force_alpha", &mpic::sim::SensorSettings::force_alpha)
      .def_prop_rw("bias", [](const mpic::sim::SensorSettings& s) { return Eigen::VectorXd(s.bias); },
                   [](mpic::sim::SensorSettings& s, nb::handle h) { s.bias = vec6(h, "bias"); })
      .def_prop_rw("offset", [](const mpic::sim::SensorSettings& s) { return Eigen::VectorXd(s.offset); },
                   [](mpic::sim::SensorSettings& s, nb::handle h) { s.offset = vec6(h, "offset"); })
      .def_prop_rw("max_jump", [](const mpic::sim::SensorSettings& s) { return Eigen::VectorXd(s.max_jump); },
                   [](mpic::sim::SensorSettings& s, nb::handle h) { s.max_jump = vec6(h, "max_jump"); })
      .def_rw("jump_hold", &mpic::sim::SensorSettings::jump_hold)
      .def_rw("ft_fresh", &mpic::sim::SensorSettings::ft_fresh)
      .def_rw("noise_capacity", &mpic::sim::SensorSettings::noise_capacity);

  nb::class_<PySensors>(sm, "SimSensors", "The sensor model's per-packet state (see mpic.sim.sensors).")
      .def(
          "__init__",
          [](PySensors* self, const std::string& lib, nb::object m, nb::object arm, const mpic::sim::SensorSettings& s) {
            try {
              new (self) PySensors(lib, m, arm, s);
            } catch (const std::invalid_argument& e) {
              throw nb::value_error(e.what());
            }
          },
          "library"_a, "model"_a, "arm_controller"_a, "settings"_a)
      .def(
          "reset",
          [](PySensors& s, nb::handle q, double t) {
            Eigen::VectorXd qq(s.s.dof());
            nb::object keep;
            Arr a = as_array(q, keep, "q");
            if (a.ndim() != 1 || a.shape(0) != static_cast<std::size_t>(qq.size()))
              throw nb::value_error("q: expected one value per joint");
            for (Eigen::Index i = 0; i < qq.size(); ++i) qq[i] = a.data()[i];
            s.s.reset(qq, t);
          },
          "q"_a, "t"_a)
      .def(
          "push_noise",
          [](PySensors& s, Ref2 rows) {
            if (rows.shape(1) != 6) throw nb::value_error("rows: expected shape (k, 6)");
            if (!s.s.push_noise(rows.data(), static_cast<long>(rows.shape(0))))
              throw nb::value_error("rows: more than the noise ring holds");
          },
          "rows"_a)
      .def_prop_ro("noise_available", [](const PySensors& s) { return s.s.noise_available(); })
      .def_prop_ro("noise_capacity", [](const PySensors& s) { return s.s.settings().noise_capacity; })
      .def(
          "read_packet",
          [](PySensors& s, nb::handle d) {
            s.s.read_packet(model_ptr(s.model), data_ptr(d), s.pk);
            return nb::make_tuple(s.pk.seq, s.pk.stamp, Eigen::VectorXd(s.pk.q), Eigen::VectorXd(s.pk.wrench));
          },
          "data"_a, "(seq, stamp, q, wrench): the packet the interface delivers now (one noise row).")
      .def(
          "measure_packet",
          [](PySensors& s, std::int64_t seq, double stamp, nb::handle q, nb::handle w, double now) {
            s.pk.seq = seq;
            s.pk.stamp = stamp;
            nb::object k1;
            Arr a = as_array(q, k1, "q");
            if (a.ndim() != 1 || a.shape(0) != static_cast<std::size_t>(s.s.dof()))
              throw nb::value_error("q: expected one value per joint");
            for (int i = 0; i < s.s.dof(); ++i) s.pk.q[i] = a.data()[i];
            s.pk.wrench = vec6(w, "wrench");
            return measurement(s.s.measure(s.pk, now));
          },
          "seq"_a, "stamp"_a, "q"_a, "wrench"_a, "now"_a)
      .def(
          "measure", [](PySensors& s, nb::handle d) { return measurement(s.s.measure(model_ptr(s.model), data_ptr(d))); },
          "data"_a)
      .def("last", [](const PySensors& s) { return measurement(s.s.last()); },
           "(q, dq, f, f_ff, wrench_raw, stamp, seq, stale, age, ft_age, flags) of the last measurement.")
      .def_prop_ro("q", [](const PySensors& s) { return Eigen::VectorXd(s.s.q()); });

  nb::class_<mpic::sim::LoopSettings>(sm, "LoopSettings")
      .def(nb::init<>())
      .def_rw("dt", &mpic::sim::LoopSettings::dt)
      .def_rw("nsub", &mpic::sim::LoopSettings::nsub)
      .def_rw("ft_timeout", &mpic::sim::LoopSettings::ft_timeout)
      .def_rw("stale_timeout", &mpic::sim::LoopSettings::stale_timeout)
      .def_rw("controller_time", &mpic::sim::LoopSettings::controller_time)
      .def_rw("feed_raw", &mpic::sim::LoopSettings::feed_raw)
      .def_rw("friction_every_step", &mpic::sim::LoopSettings::friction_every_step)
      .def_rw("accel_alpha", &mpic::sim::LoopSettings::accel_alpha)
      .def_rw("status_brake", &mpic::sim::LoopSettings::status_brake)
      .def_rw("columns", &mpic::sim::LoopSettings::columns)
      .def_rw("col_q", &mpic::sim::LoopSettings::col_q)
      .def_rw("col_dq", &mpic::sim::LoopSettings::col_dq)
      .def_rw("col_tau", &mpic::sim::LoopSettings::col_tau)
      .def_rw("col_flags", &mpic::sim::LoopSettings::col_flags)
      .def_rw("col_ctrl_flags", &mpic::sim::LoopSettings::col_ctrl_flags);

  nb::class_<PyLoop>(sm, "SimLoop", "The compiled control tick (see mpic.sim.simulation).")
      .def(
          "__init__",
          [](PyLoop* self, const mpic::sim::LoopSettings& st, nb::object arm, nb::object sens, nb::object fric,
             nb::object m, nb::object d) {
            try {
              new (self) PyLoop(st, arm, sens, fric, m, d);
            } catch (const std::invalid_argument& e) {
              throw nb::value_error(e.what());
            }
          },
          "settings"_a, "arm_controller"_a, "sensors"_a, "friction"_a.none(), "model"_a, "data"_a)
      .def("sense", [](PyLoop& l) { l.loop.sense(); },
           "1. sensing (no fault injection; SimSensors.measure_packet is the tick's sensing with it).")
      .def(
          "control",
          [](PyLoop& l, Ref2 P, Ref2 V, Ref2 A, nb::handle u) {
            const int H = l.arm->ctrl.horizon();
            check_ref2(P, H, "p_ref");
            check_ref2(V, H, "v_ref");
            check_ref2(A, H, "a_ref");
            if (!u.is_none()) {
              nb::object keep;
              Arr a = as_array(u, keep, "u");
              bool ok = a.ndim() == 1 && a.shape(0) == 6;
              for (int j = 0; j < 6; ++j) l.u[j] = ok ? a.data()[j] : std::numeric_limits<double>::quiet_NaN();
              l.loop.control(P.data(), V.data(), A.data(), &l.u);
            } else {
              l.loop.control(P.data(), V.data(), A.data(), nullptr);
            }
          },
          "p_ref"_a, "v_ref"_a, "a_ref"_a, "u"_a.none() = nb::none(), "2. the arm controller's step.")
      .def_prop_ro("brake_due", [](const PyLoop& l) { return l.loop.brake_due(); },
                   "The next control() brakes (stale packet, F/T timeout).")
      .def("post", [](PyLoop& l) { l.loop.post(); }, "3. the loop's flags and the acceleration estimate.")
      .def("physics", [](PyLoop& l) { l.loop.physics(); }, "4. torques, friction, mj_step x nsub.")
      .def(
          "log",
          [](PyLoop& l, long k, Rows row, Ref2 P, Ref2 V, Ref2 A) {
            if (row.shape(0) != 1 || row.shape(1) != static_cast<std::size_t>(l.loop.settings().columns))
              throw nb::value_error("row: expected shape (1, columns)");
            l.loop.log(k, row.data(), P.data(), V.data(), A.data());
          },
          "k"_a, "row"_a, "p_ref"_a, "v_ref"_a, "a_ref"_a, "5. the log row of step k.")
      .def(
          "run",
          [](PyLoop& l, long k0, Ref3 P, Ref3 V, Ref3 A, Rows rows, Flags flags, Flags ctrl_flags) {
            const std::size_t H = static_cast<std::size_t>(l.arm->ctrl.horizon()), n = rows.shape(0);
            for (const Ref3* r : {&P, &V, &A})
              if (r->shape(0) != n || r->shape(1) != H || r->shape(2) != 6)
                throw nb::value_error("references: expected shape (rows, H, 6)");
            if (rows.shape(1) != static_cast<std::size_t>(l.loop.settings().columns) || flags.shape(0) != n ||
                ctrl_flags.shape(0) != n)
              throw nb::value_error("rows / flags: sizes do not match");
            nb::gil_scoped_release release;
            return l.loop.run(k0, static_cast<long>(n), P.data(), V.data(), A.data(), rows.data(), flags.data(),
                              ctrl_flags.data());
          },
          "k0"_a, "p_ref"_a, "v_ref"_a, "a_ref"_a, "rows"_a, "flags"_a, "ctrl_flags"_a,
          "Steps k0 .. k0 + len(rows) - 1, each 1.-5.; returns the number of steps.")
      .def_prop_ro("flags", [](const PyLoop& l) { return l.loop.flags(); })
      .def_prop_ro("status", [](const PyLoop& l) { return l.loop.status(); })
      .def_prop_ro("acceleration", [](const PyLoop& l) { return Eigen::VectorXd(l.loop.acceleration()); })
      .def_prop_ro("output", [](const PyLoop& l) { return l.loop.output(); }, "The arm step's output (a copy).")
      .def("measurement", [](const PyLoop& l) { return measurement(l.loop.measurement()); });
}

}  // namespace mpic_py
