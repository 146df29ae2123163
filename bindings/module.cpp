// Python binding of the mpic core (nanobind). Names mirror the C++ API one to one;
// Python-specific conveniences (vector-or-matrix impedance, broadcast references) are noted.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/pair.h>

#include <mpic/mpic.hpp>
#include <mpic/control/energy_tank.hpp>
#include <mpic/log_columns.hpp>

#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "common.hpp"

using namespace mpic_py;

namespace {
mpic::QpBackend parse_backend(nb::handle h) {
  mpic::QpBackend b;
  if (nb::try_cast(h, b, false)) return b;
  std::string s;
  if (nb::try_cast(h, s)) {
    if (s == "dual_active_set" || s == "das") return mpic::QpBackend::kDualActiveSet;
    if (s == "qpoases") return mpic::QpBackend::kQpOases;
    throw nb::value_error(("backend: unknown backend '" + s + "' (expected 'dual_active_set' or 'qpoases')").c_str());
  }
  throw nb::value_error("backend: must be a QpBackend or a string");
}

mpic::QpFactorization parse_factorization(nb::handle h) {
  mpic::QpFactorization f;
  if (nb::try_cast(h, f, false)) return f;
  std::string s;
  if (nb::try_cast(h, s)) {
    if (s == "null_space") return mpic::QpFactorization::kNullSpace;
    if (s == "range_space") return mpic::QpFactorization::kRangeSpace;
    throw nb::value_error(("factorization: unknown factorization '" + s + "' (expected 'null_space' or 'range_space')").c_str());
  }
  throw nb::value_error("factorization: must be a QpFactorization or a string");
}


// A Limits vector field (kLimitFields) as a writable numpy view, with a size-checked setter.
void limits_vec(nb::class_<mpic::Limits>& cls, const mpic::LimitField& f) {
  VectorXd mpic::Limits::*member = f.member;
  std::string nm = f.name;
  const std::string doc = std::string("[") + f.unit + "] " + f.help;  // (nanobind copies it)
  cls.def_prop_rw(
      f.name,
      [member](nb::handle self) {
        mpic::Limits& L = nb::cast<mpic::Limits&>(self);
        VectorXd& v = L.*member;
        size_t shape[1] = {static_cast<size_t>(v.size())};
        return nb::ndarray<nb::numpy, double, nb::ndim<1>>(v.data(), 1, shape, self);
      },
      [member, nm](mpic::Limits& L, nb::handle value) {
        VectorXd& v = L.*member;
        VectorXd tmp(v.size());
        nb::object keep;
        Arr a = as_array(value, keep, ("limits." + nm).c_str());
        if (a.ndim() == 0 || (a.ndim() == 1 && a.shape(0) == 1 && v.size() != 1)) {
          tmp.setConstant(a.data()[0]);
        } else if (a.ndim() == 1 && static_cast<Eigen::Index>(a.shape(0)) == v.size()) {
          std::memcpy(tmp.data(), a.data(), sizeof(double) * v.size());
        } else {
          throw nb::value_error(("limits." + nm + ": expected a scalar or shape (" + std::to_string(v.size()) +
                                 ",), got ndim=" + std::to_string(a.ndim()))
                                    .c_str());
        }
        for (Eigen::Index i = 0; i < tmp.size(); ++i)
          if (std::isnan(tmp[i]))
            throw nb::value_error(("limits." + nm + "[" + std::to_string(i) + "]: must not be NaN").c_str());
        v = tmp;
      },
      doc.c_str());
}

// Limits.FIELDS / Limits.FLAGS: the tables of include/mpic/mpc/limits.hpp for the Python side
// (the task file's `limits:` section and its builder loop over them).
nb::tuple limits_fields_table() {
  nb::list out;
  for (const mpic::LimitField& f : mpic::kLimitFields) {
    const bool box = f.rule != mpic::LimitRule::kPositive;
    nb::dict d;
    d["name"] = f.name;
    d["unit"] = f.unit;
    d["rule"] = f.rule == mpic::LimitRule::kMin ? "min" : f.rule == mpic::LimitRule::kMax ? "max" : "positive";
    d["zero"] = f.zero == mpic::LimitZero::kAny ? "any" : f.zero == mpic::LimitZero::kExpected ? "expected" : "required";
    d["symbol"] = f.symbol;
    d["help"] = f.help;
    d["none"] = box && f.rule == mpic::LimitRule::kMin ? -std::numeric_limits<double>::infinity()
                                                        : std::numeric_limits<double>::infinity();
    out.append(d);
  }
  return nb::tuple(out);
}

}  // namespace

NB_MODULE(_core, mod) {
  mod.doc() = "mpic core: model predictive impedance control (C++17, Eigen)";
  mod.attr("__version__") = MPIC_VERSION_STRING;

  nb::enum_<mpic::Status>(mod, "Status", "Outcome of one controller update (every status has a finite command).")
      .value("OPTIMAL", mpic::Status::kOptimal)
      .value("SOFT_CONSTRAINTS_RELAXED", mpic::Status::kSoftConstraintsRelaxed)
      .value("INFEASIBLE", mpic::Status::kInfeasible)
      .value("ITERATION_LIMIT", mpic::Status::kIterationLimit)
      .value("INVALID_INPUT", mpic::Status::kInvalidInput)
      .value("SOLVER_ERROR", mpic::Status::kSolverError)
      .value("STALE_INPUT", mpic::Status::kStaleInput)
      .value("TIME_LIMIT", mpic::Status::kTimeLimit);
  nb::enum_<mpic::Flag>(mod, "Flag", nb::is_arithmetic(), "Bits of MpicOutput.flags.")
      .value("NONE", mpic::kFlagNone)
      .value("NON_FINITE", mpic::kFlagNonFinite)
      .value("OUT_OF_RANGE", mpic::kFlagOutOfRange)
      .value("FORCE_JUMP", mpic::kFlagForceJump)
      .value("TIME_BACKWARDS", mpic::kFlagTimeBackwards)
      .value("TIME_GAP", mpic::kFlagTimeGap)
      .value("FALLBACK", mpic::kFlagFallback)
      .value("FORCE_LIMIT", mpic::kFlagForceLimit)
      .value("SHIFTED_PLAN", mpic::kFlagShiftedPlan)
      .value("RELAXED_HARD", mpic::kFlagRelaxedHard)
      .value("FORCE_FEEDTHROUGH", mpic::kFlagForceFeedthrough)
      .value("FEEDTHROUGH_WITHHELD", mpic::kFlagFeedthroughWithheld)
      .value("SAFE_CUT", mpic::kFlagSafeCut)
      .value("CUT_RELAXED", mpic::kFlagCutRelaxed)
      .value("BAD_SIZE", mpic::kFlagBadSize);
  mod.def("status_name", [](mpic::Status s) { return std::string(mpic::to_string(s)); });

  nb::enum_<mpic::QpBackend>(mod, "QpBackend")
      .value("DUAL_ACTIVE_SET", mpic::QpBackend::kDualActiveSet)
      .value("QPOASES", mpic::QpBackend::kQpOases);
  nb::enum_<mpic::QpFactorization>(mod, "QpFactorization",
                                   "Active-set representation of the built-in QP solver (same iterations either way).")
      .value("NULL_SPACE", mpic::QpFactorization::kNullSpace, "J = L^-T Q updated per iteration: O(n^2)")
      .value("RANGE_SPACE", mpic::QpFactorization::kRangeSpace, "tables L^-1 N, P^-1 N of setup: O(n q + rows)");
  nb::enum_<mpic::QpStatus>(mod, "QpStatus")
      .value("OPTIMAL", mpic::QpStatus::kOptimal)
      .value("INFEASIBLE", mpic::QpStatus::kInfeasible)
      .value("ITERATION_LIMIT", mpic::QpStatus::kIterationLimit)
      .value("ERROR", mpic::QpStatus::kError)
      .value("TIME_LIMIT", mpic::QpStatus::kTimeLimit);

  // ------------------------------------------------------------------ clocks of the time budget
  nb::class_<mpic::Clock>(mod, "Clock", "Time source of MpicSettings.max_solve_time (C++ mpic::Clock).");
  nb::class_<mpic::StepClock, mpic::Clock>(
      mod, "StepClock",
      "A deterministic clock for tests: every read returns the current value, then adds `increment` [s].")
      .def(nb::init<double, double>(), "increment"_a = 1e-6, "start"_a = 0.0)
      .def_prop_ro("reads", &mpic::StepClock::reads, "how often the clock was read")
      .def_prop_rw("value", &mpic::StepClock::value, &mpic::StepClock::set, "the next reading [s]")
      .def("set_increment", &mpic::StepClock::set_increment, "increment"_a);

  // ------------------------------------------------------------------ Impedance (eq. 5, 11)
  nb::class_<mpic::Impedance>(mod, "Impedance",
                              "Target impedance M_v, D_v, K_v (eq. 5). Each a length-m vector (diagonal) or an "
                              "m x m SPD matrix. f_ext is the wrench the end effector exerts on the environment.")
      .def("__init__",
           [](mpic::Impedance* self, nb::handle mass, nb::handle damping, nb::handle stiffness) {
             new (self) mpic::Impedance(as_matrix_or_diag(mass, "mass"), as_matrix_or_diag(damping, "damping"),
                                        as_matrix_or_diag(stiffness, "stiffness"));
           },
           "mass"_a, "damping"_a, "stiffness"_a)
      .def_prop_ro("dim", &mpic::Impedance::dim)
      .def_prop_ro("mass", [](const mpic::Impedance& i) { return MatrixXd(i.mass()); })
      .def_prop_ro("damping", [](const mpic::Impedance& i) { return MatrixXd(i.damping()); })
      .def_prop_ro("stiffness", [](const mpic::Impedance& i) { return MatrixXd(i.stiffness()); })
      .def_prop_ro("gain", [](const mpic::Impedance& i) { return MatrixXd(i.gain()); },
                   "K = M_v^-1 [D_v K_v I] (eq. 11)")
      .def_prop_ro("is_diagonal", &mpic::Impedance::is_diagonal);

  // ------------------------------------------------------------------ Limits (eq. 25)
  auto lim = nb::class_<mpic::Limits>(mod, "Limits",
                                      "Per-axis bounds (length-m arrays, +-inf = none) on predicted position, "
                                      "velocity, acceleration and delta_u. FIELDS lists the vector fields (name, "
                                      "unit, rule, help), FLAGS the soft flags.");
  lim.def(nb::init<int>(), "m"_a)
      .def_prop_ro("dim", &mpic::Limits::dim)
      .def("set_jerk",
           [](mpic::Limits& L, nb::handle jmin, nb::handle jmax, double dt) {
             VectorXd a(L.dim()), b(L.dim());
             copy_vector(jmin, a, "jerk_min");
             copy_vector(jmax, b, "jerk_max");
             L.set_jerk(a, b, dt);
           },
           "jerk_min"_a, "jerk_max"_a, "dt"_a, "Sets the delta_u box to dt*[jerk_min, jerk_max] (jerk in m/s^3).")
      .def("validate", &mpic::Limits::validate, "m"_a)
      .def("__repr__", [](const mpic::Limits& L) { return "<mpic.Limits m=" + std::to_string(L.dim()) + ">"; });
  for (const mpic::LimitField& f : mpic::kLimitFields) limits_vec(lim, f);
  for (const mpic::LimitFlag& f : mpic::kLimitFlags) lim.def_rw(f.name, f.member, f.help);
  lim.attr("FIELDS") = limits_fields_table();
  {
    nb::list flags;
    for (const mpic::LimitFlag& f : mpic::kLimitFlags) {
      nb::dict d;
      d["name"] = f.name;
      d["help"] = f.help;
      flags.append(d);
    }
    lim.attr("FLAGS") = nb::tuple(flags);
  }
  lim.def("set_velocity_directions",
           [](mpic::Limits& L, nb::handle dirs, nb::handle vmax) {
             nb::object k1, k2;
             Arr d = as_array(dirs, k1, "limits.velocity_directions");
             Arr v = as_array(vmax, k2, "limits.velocity_direction_max");
             if (d.ndim() != 2) throw nb::value_error("limits.velocity_directions: must be a 2-D array (r, m)");
             if (v.ndim() != 1) throw nb::value_error("limits.velocity_direction_max: must be a 1-D array (r,)");
             MatrixXd directions(d.shape(0), d.shape(1));
             for (size_t i = 0; i < d.shape(0); ++i)
               for (size_t j = 0; j < d.shape(1); ++j) directions(i, j) = d.data()[i * d.shape(1) + j];
             VectorXd max_speed(v.shape(0));
             std::memcpy(max_speed.data(), v.data(), sizeof(double) * max_speed.size());
             if (directions.rows() > 0 && directions.cols() != L.dim())
               throw nb::value_error(("limits.velocity_directions: expected " + std::to_string(L.dim()) +
                                      " columns, got " + std::to_string(directions.cols())).c_str());
             L.set_velocity_directions(directions, max_speed);
           },
           "directions"_a, "max_speed"_a, "Rows d_j' pdot_k <= max_speed[j] on predicted velocities.")
      .def_prop_ro("velocity_directions", [](const mpic::Limits& L) { return MatrixXd(L.velocity_directions); })
      .def_prop_ro("velocity_direction_max", [](const mpic::Limits& L) { return VectorXd(L.velocity_direction_max); });

  // ------------------------------------------------------------------ prediction model (eq. 7, 13)
  nb::class_<mpic::DiscreteModel>(mod, "DiscreteModel", "Task-space double integrator, exact ZOH (eq. 7, 13).")
      .def(nb::init<int, double>(), "m"_a, "dt"_a)
      .def_ro("m", &mpic::DiscreteModel::m)
      .def_ro("dt", &mpic::DiscreteModel::dt)
      .def_ro("Ac", &mpic::DiscreteModel::Ac)
      .def_ro("Bc", &mpic::DiscreteModel::Bc)
      .def_ro("A", &mpic::DiscreteModel::A)
      .def_ro("B", &mpic::DiscreteModel::B);

  // ------------------------------------------------------------------ IC (eq. 6, 14)
  nb::class_<mpic::ImpedanceController>(mod, "ImpedanceController", "Impedance control u = u_r + K(x_r - x) (eq. 6).")
      .def(nb::init<const mpic::Impedance&>(), "impedance"_a)
      .def_prop_ro("impedance", &mpic::ImpedanceController::impedance, "the target impedance (a copy)")
      .def_prop_ro("dim", &mpic::ImpedanceController::dim)
      .def_prop_ro("gain", [](const mpic::ImpedanceController& c) { return MatrixXd(c.gain()); })
      .def("update",
           [](const mpic::ImpedanceController& c, nb::handle x0, nb::handle x_ref, nb::handle u_ref) {
             const int m = c.dim();
             VectorXd x(3 * m), xr(3 * m), ur(m), u(m);
             copy_vector(x0, x, "x0");
             copy_vector(x_ref, xr, "x_ref");
             copy_vector(u_ref, ur, "u_ref");
             c.update(x, xr, ur, u);
             return u;
           },
           "x0"_a, "x_ref"_a, "u_ref"_a, "u = u_ref + K (x_ref - x0); x0, x_ref shape (3m,), u_ref shape (m,).")
      .def("set_impedance",
           [](mpic::ImpedanceController& c, nb::handle imp, nb::handle damping, nb::handle stiffness) {
             c.set_impedance(impedance_arg(imp, damping, stiffness));
           },
           "impedance"_a, "damping"_a.none() = nb::none(), "stiffness"_a.none() = nb::none(),
           "Online impedance: a mpic.Impedance, or (mass, damping, stiffness). The next update() uses it.");

  bind_energy_tank(mod);  // bindings/energy_tank.cpp
  bind_problem(mod);      // bindings/problem.cpp

  // ------------------------------------------------------------------ MPIC (eq. 15-25)
  nb::class_<mpic::MpicOutput>(mod, "MpicOutput", "Result of one MPIC update.")
      .def_ro("u", &mpic::MpicOutput::u, "command u_0 = u_prev + du_0 [m/s^2]")
      .def_ro("du", &mpic::MpicOutput::du, "planned du_0..du_{H-1}, flattened (mH,)")
      .def_ro("x_pred", &mpic::MpicOutput::x_pred, "predicted x_1..x_H, shape (H, 3m)")
      .def_ro("slack_variables", &mpic::MpicOutput::slack_variables)
      .def_prop_ro("status", [](const mpic::MpicOutput& o) { return o.status; })
      .def_ro("flags", &mpic::MpicOutput::flags, "bitwise OR of mpic.Flag values")
      .def_ro("iterations", &mpic::MpicOutput::iterations)
      .def_ro("active_constraints", &mpic::MpicOutput::active_constraints, "active at the solution (-1 = unknown)")
      .def_ro("slack", &mpic::MpicOutput::slack, "largest predicted soft-bound violation (physical units)")
      .def_ro("solve_time", &mpic::MpicOutput::solve_time, "wall time of update() [s]")
      .def("__repr__", [](const mpic::MpicOutput& o) {
        return std::string("<mpic.MpicOutput status=") + mpic::to_string(o.status) +
               " iterations=" + std::to_string(o.iterations) + ">";
      });

  // MpicSettings: the C++ struct itself, so that every default lives in C++ once
  // (include/mpic/control/controller.hpp). MPIC(..., settings=..., field=value) starts from it.
  {
    using S = mpic::MpicSettings;
    auto cls = nb::class_<S>(mod, "MpicSettings",
                             "Settings of mpic.MPIC (C++ mpic::MpicSettings); the defaults are the C++ ones. "
                             "FIELDS lists the field names.");
    cls.def(nb::init<>())
        .def_rw("dt", &S::dt, "sampling period T_s [s]")
        .def_rw("horizon", &S::horizon, "H (eq. 15)")
        .def_rw("max_iterations", &S::max_iterations,
                "QP iteration cap per QP (per axis on the split path); 0 = auto, 3 (variables + rows), >= 100")
        .def_rw("soft_penalty_linear", &S::soft_penalty_linear, "w1: exact-penalty weight on the slack (du units)")
        .def_rw("soft_penalty_quadratic", &S::soft_penalty_quadratic, "w2: keeps the QP strictly convex in the slacks")
        .def_rw("soft_speed_first", &S::soft_speed_first,
                "soft speed rows kept whenever they can be, else relaxed the least (docs/theory.md 8.1); "
                "False: weighed by w1 like the other soft rows")
        .def_rw("max_abs_input", &S::max_abs_input, "plausibility bound on every input entry")
        .def_rw("lookahead_steps", &S::lookahead_steps,
                "look-ahead stages after the horizon for position/velocity/direction bounds; -1 = auto, 0 = the paper's")
        .def_prop_rw(
            "factorization", [](const S& st) { return st.factorization; },
            [](S& st, nb::handle f) { st.factorization = parse_factorization(f); },
            "the built-in QP solver's factorization: QpFactorization or 'null_space' (default) / 'range_space'")
        .def_rw("decouple", &S::decouple, "per-axis split: -1 = auto, 0 = off, 1 = required")
        .def_rw("max_force_jump", &S::max_force_jump, "force plausibility: largest accepted jump per sample [N] (inf = off)")
        .def_rw("force_jump_hold", &S::force_jump_hold, "samples a rejected force jump is held at most")
        .def_rw("max_time_gap", &S::max_time_gap, "largest timestamp gap before braking [s]; 0 = auto (5 dt)")
        .def_rw("max_solve_time", &S::max_solve_time, "time budget of one update [s]; inf = none")
        .def_rw("time_check_interval", &S::time_check_interval, "solver iterations between clock reads (with max_solve_time)")
        .def_rw("force_feedthrough", &S::force_feedthrough,
                "the Delta-u box bounds du_0 + M_v^-1 (f_0 - f_-1): the impedance law's answer to a force change "
                "(eq. 6) passes it; False = the paper's box on du_0 alone")
        .def_prop_rw(
            "weight",
            [](const S& st) -> nb::object {
              if (st.weight.size() == 0) return nb::none();
              return nb::cast(MatrixXd(st.weight));
            },
            [](S& st, nb::handle w) { st.weight = w.is_none() ? MatrixXd() : as_matrix_or_diag(w, "weight"); },
            nb::arg("value").none(), "R of the QP (m x m SPD); None = identity; m values = diagonal")
        .def_prop_rw(
            "backend", [](const S& st) { return st.backend; },
            [](S& st, nb::handle b) { st.backend = parse_backend(b); },
            "QP backend: QpBackend or 'dual_active_set' / 'qpoases'")
        .def("validate", [](const S& st) { st.validate(); }, "ValueError naming the field when a value is out of range")
        .def("__copy__", [](const S& st) { return S(st); })
        .def("__repr__", [](nb::handle self) {
          std::string r = "MpicSettings(";
          nb::tuple fields = nb::cast<nb::tuple>(self.attr("FIELDS"));
          for (size_t i = 0; i < fields.size(); ++i) {
            if (i) r += ", ";
            std::string k = nb::cast<std::string>(fields[i]);
            r += k + "=" + nb::cast<std::string>(nb::repr(self.attr(k.c_str())));
          }
          return r + ")";
        });
    cls.attr("FIELDS") = nb::make_tuple("dt", "horizon", "weight", "backend", "max_iterations", "soft_penalty_linear",
                                        "soft_penalty_quadratic", "max_abs_input", "lookahead_steps", "decouple",
                                        "factorization", "max_force_jump", "force_jump_hold", "max_time_gap", "max_solve_time",
                                        "time_check_interval", "force_feedthrough", "soft_speed_first");
  }

  nb::class_<PyMPIC>(mod, "MPIC", "Model predictive impedance controller (eq. 15-25).")
      .def("__init__",
           [](PyMPIC* self, const mpic::Impedance& imp, nb::handle dt, nb::handle horizon, const mpic::Limits* limits,
              nb::handle weight, const mpic::MpicSettings* settings, nb::kwargs overrides) {
             nb::object s = nb::cast(settings ? *settings : mpic::MpicSettings());  // a copy
             nb::tuple fields = nb::cast<nb::tuple>(s.attr("FIELDS"));
             auto set = [&](const std::string& key, nb::handle value) {
               if (value.is_none() && key != "weight") return;  // None = the setting's value
               std::string msg;
               try {
                 nb::setattr(s, key.c_str(), value);
                 return;
               } catch (nb::python_error& e) {
                 if (e.matches(PyExc_TypeError))
                   msg = "expected " + nb::cast<std::string>(nb::type_name(s.attr(key.c_str()).type())) + ", got " +
                         nb::cast<std::string>(nb::type_name(value.type()));
                 else
                   msg = nb::cast<std::string>(nb::str(e.value()));
               } catch (nb::builtin_exception& e) {
                 msg = e.what();
               }
               if (msg.rfind(key + ":", 0) == 0) throw nb::value_error(msg.c_str());
               throw nb::value_error((key + ": " + msg).c_str());
             };
             set("dt", dt);
             set("horizon", horizon);
             if (!weight.is_none()) set("weight", weight);
             for (auto [k, v] : overrides) {
               std::string key = nb::cast<std::string>(k);
               bool known = false;
               for (size_t i = 0; i < fields.size(); ++i) known |= nb::cast<std::string>(fields[i]) == key;
               if (!known) {
                 std::string names;
                 for (size_t i = 0; i < fields.size(); ++i) names += (i ? ", " : "") + nb::cast<std::string>(fields[i]);
                 throw nb::type_error(("MPIC(): unknown keyword '" + key + "' (MpicSettings fields: " + names + ")").c_str());
               }
               if (key == "max_solve_time" && v.is_none()) continue;   // None = no budget (the default)
               set(key, v);
             }
             new (self) PyMPIC(imp, limits ? *limits : mpic::Limits(imp.dim()), nb::cast<const mpic::MpicSettings&>(s));
           },
           "impedance"_a, "dt"_a.none() = nb::none(), "horizon"_a.none() = nb::none(), "limits"_a.none() = nb::none(),
           "weight"_a.none() = nb::none(), "settings"_a.none() = nb::none(), "overrides"_a,
           "MPIC(impedance, dt=None, horizon=None, limits=None, weight=None, settings=None, **fields): the settings are "
           "mpic.MpicSettings() (C++ defaults) or `settings`, with any of its FIELDS given as keywords on top "
           "(None = keep).")
      .def(
          "update",
          [](PyMPIC& self, nb::handle x0, nb::handle u_prev, nb::handle x_ref, nb::handle u_ref, double t) {
            self.in.t = t;
            copy_vector(x0, self.in.x0, "x0");
            copy_vector(u_prev, self.in.u_prev, "u_prev");
            copy_rows(x_ref, self.in.x_ref, "x_ref");
            copy_rows(u_ref, self.in.u_ref, "u_ref");
            self.ctrl.update(self.in, self.out);
            return self.out;  // a copy
          },
          "x0"_a, "u_prev"_a, "x_ref"_a, "u_ref"_a, "t"_a = std::numeric_limits<double>::quiet_NaN(),
          "One control step (t: measurement time [s], NaN = unchecked). x0 (3m,) = [pdot, p, f_ext]; u_prev (m,); x_ref (H,3m) or (3m,); u_ref (H,m) or (m,).")
      .def("reset",
           [](PyMPIC& self, nb::handle u_prev) {
             VectorXd u(self.ctrl.dim());
             copy_vector(u_prev, u, "u_prev");
             self.ctrl.reset(u);
           },
           "u_prev"_a, "Clears the warm start.")
      .def_prop_ro("settings", [](const PyMPIC& s) { return s.ctrl.settings(); }, "the settings in use (a copy)")
      .def_prop_ro("dim", [](const PyMPIC& s) { return s.ctrl.dim(); })
      .def_prop_ro("horizon", [](const PyMPIC& s) { return s.ctrl.horizon(); })
      .def_prop_ro("dt", [](const PyMPIC& s) { return s.ctrl.settings().dt; })
      .def_prop_ro("backend", [](const PyMPIC& s) { return s.ctrl.settings().backend; })
      .def_prop_ro("max_iterations", [](const PyMPIC& s) { return s.ctrl.settings().max_iterations; })
      .def_prop_ro("decoupled", [](const PyMPIC& s) { return s.ctrl.decoupled(); })
      .def_prop_ro("impedance", [](const PyMPIC& s) { return s.ctrl.impedance(); }, "the target impedance (a copy)")
      .def_prop_ro("problem", [](PyMPIC& s) -> const mpic::CondensedProblem& { return s.ctrl.refreshed_problem(); },
                   nb::rv_policy::reference_internal)
      .def("set_max_iterations", [](PyMPIC& s, int n) { s.ctrl.set_max_iterations(n); }, "n"_a)
      .def_prop_ro("limits", [](const PyMPIC& s) { return s.ctrl.limits(); }, "the limits in use (a copy)")
      .def("set_impedance",
           [](PyMPIC& s, nb::handle imp, nb::handle damping, nb::handle stiffness) {
             s.ctrl.set_impedance(impedance_arg(imp, damping, stiffness));
           },
           "impedance"_a, "damping"_a.none() = nb::none(), "stiffness"_a.none() = nb::none(),
           "Online impedance, in place (no allocation in C++): a mpic.Impedance or (mass, damping, stiffness). "
           "The next update() uses it; limits, u_prev and the warm start stay.")
      .def("set_limits", [](PyMPIC& s, const mpic::Limits& lim) { s.ctrl.set_limits(lim); }, "limits"_a,
           "New bound values with the same rows, in place (ValueError when rows would change: use request_limits).")
      .def("request_impedance",
           [](PyMPIC& s, nb::handle imp, nb::handle damping, nb::handle stiffness) {
             mpic::Impedance i = impedance_arg(imp, damping, stiffness);
             nb::gil_scoped_release nogil;
             s.ctrl.request_impedance(i);
           },
           "impedance"_a, "damping"_a.none() = nb::none(), "stiffness"_a.none() = nb::none(),
           "From another thread: builds the controller for a new impedance there; the next update() swaps it in.")
      .def("request_limits",
           [](PyMPIC& s, const mpic::Limits& lim) {
             nb::gil_scoped_release nogil;
             s.ctrl.request_limits(lim);
           },
           "limits"_a, "From another thread: any new limits, swapped in by the next update().")
      .def_prop_ro("request_pending", [](const PyMPIC& s) { return s.ctrl.request_pending(); })
      .def_prop_ro("requests_applied", [](const PyMPIC& s) { return s.ctrl.requests_applied(); })
      .def_prop_ro("max_solve_time", [](const PyMPIC& s) { return s.ctrl.settings().max_solve_time; },
                   "time budget of update() [s] (inf = none)")
      .def_prop_ro("time_check_interval", [](const PyMPIC& s) { return s.ctrl.settings().time_check_interval; })
      .def(
          "set_clock", [](PyMPIC& s, mpic::Clock* c) { s.ctrl.set_clock(c); }, "clock"_a.none(), nb::keep_alive<1, 2>(),
          "The clock of max_solve_time and solve_time (None = the steady clock); kept alive by the controller.")
      .def("status_counts", [](const PyMPIC& s) {
        nb::dict d;
        const auto& c = s.ctrl.status_counts();
        for (int i = 0; i < mpic::kStatusCount; ++i)
          d[mpic::to_string(static_cast<mpic::Status>(i))] = c[i];
        return d;
      });

  // ------------------------------------------------------------------ raw QP access (tests, benchmarks)
  mod.def(
      "solve_qp",
      [](const MatrixXd& P, const VectorXd& q, const MatrixXd& G, const VectorXd& lb, const VectorXd& ub,
         const VectorXd& lbA, const VectorXd& ubA, nb::handle backend, int max_iterations,
         nb::handle factorization) {
        auto solver = mpic::make_qp_solver(parse_backend(backend));
        mpic::QpSettings s;
        s.max_iterations = max_iterations;
        s.factorization = parse_factorization(factorization);
        const Eigen::Index n = P.rows();
        if (q.size() != n || lb.size() != n || ub.size() != n || (G.rows() > 0 && G.cols() != n) ||
            lbA.size() != G.rows() || ubA.size() != G.rows())
          throw nb::value_error("solve_qp: inconsistent sizes");
        solver->setup(P, G, s);
        VectorXd z = VectorXd::Zero(n), y = VectorXd::Zero(n + G.rows());
        mpic::QpResult r = solver->solve(q, lb, ub, lbA, ubA, z, y);
        return nb::make_tuple(r.status, z, y, r.iterations);
      },
      "P"_a, "q"_a, "G"_a, "lb"_a, "ub"_a, "lbA"_a, "ubA"_a, "backend"_a = "dual_active_set",
      "max_iterations"_a = 1000, "factorization"_a = "null_space",
      "min 1/2 z'Pz + q'z s.t. lb <= z <= ub, lbA <= G z <= ubA. Returns (status, z, y, iterations) with "
      "P z + q = y[:n] + G' y[n:]. factorization: the built-in solver's QpFactorization.");
  {  // the log's column map (mpic/log_columns.hpp): mpic.logs.columns builds COLUMNS from it
    nb::list groups;
    for (const mpic::logcols::ColumnGroup& g : mpic::logcols::kGroups) {
      nb::list names;
      for (int i = 0; i < g.width; ++i) names.append(g.names[i]);
      groups.append(nb::make_tuple(g.key, nb::tuple(names)));
    }
    mod.attr("LOG_COLUMN_GROUPS") = nb::tuple(groups);
  }
  bind_fri(mod);  // bindings/fri.cpp
#ifdef MPIC_WITH_ARM
  bind_arm(mod);  // bindings/arm.cpp
#ifdef MPIC_WITH_MUJOCO
  bind_sim(mod);  // bindings/sim.cpp
#endif
#endif
}
