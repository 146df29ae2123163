// Python binding of the energy tank (include/mpic/control/energy_tank.hpp); part of mpic._core.
#include <nanobind/nanobind.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/pair.h>

#include <mpic/mpic.hpp>
#include <mpic/control/energy_tank.hpp>

#include <string>

#include "common.hpp"

namespace mpic_py {

void bind_energy_tank(nb::module_& mod) {
  // ------------------------------------------------------------------ energy tank (variable impedance)
  nb::class_<PyEnergyTank>(mod, "EnergyTank",
                           "Energy tank that keeps online impedance changes passive (Ferraguti et al., ICRA 2013): "
                           "the damping fills it, a stiffness or inertia change spends from it.")
      .def("__init__",
           [](PyEnergyTank* self, double energy, double energy_min, double energy_max, nb::handle initial) {
             new (self) PyEnergyTank(energy, energy_min, energy_max);
             if (!initial.is_none()) self->start(impedance_arg(initial, nb::none(), nb::none()));
           },
           "energy"_a, "energy_min"_a, "energy_max"_a = std::numeric_limits<double>::infinity(),
           "initial"_a.none() = nb::none(),
           "energy, energy_min, energy_max [J] (energy_max may be inf); initial: the impedance applied now "
           "(None: the first step's desired impedance is taken as applied, without spending).")
      .def(
          "step",
          [](PyEnergyTank& t, nb::handle desired_h, nb::handle x, nb::handle x_ref, double dt) {
            mpic::Impedance desired = (nb::isinstance<nb::tuple>(desired_h) || nb::isinstance<nb::list>(desired_h))
                                          ? impedance_arg(desired_h[0], desired_h[1], desired_h[2])
                                          : impedance_arg(desired_h, nb::none(), nb::none());
            if (!t.tank) t.start(desired);
            const int m = t.tank->dim();
            nb::object k1, k2;
            Arr a = as_array(x, k1, "x"), b = as_array(x_ref, k2, "x_ref");
            if (a.ndim() != 1 || (a.shape(0) != size_t(2 * m) && a.shape(0) != size_t(3 * m)))
              throw nb::value_error(("x: expected shape (" + std::to_string(2 * m) + ",) or (" +
                                     std::to_string(3 * m) + ",)").c_str());
            if (b.ndim() != 1 || b.shape(0) != a.shape(0))
              throw nb::value_error(("x_ref: expected shape (" + std::to_string(a.shape(0)) + ",) like x").c_str());
            if (desired.dim() != m)
              throw nb::value_error(("desired: dimension " + std::to_string(desired.dim()) + ", the tank has m = " +
                                     std::to_string(m)).c_str());
            if (!(dt > 0.0) || !std::isfinite(dt)) throw nb::value_error("dt: must be > 0 and finite [s]");
            Eigen::Map<const VectorXd> xv(a.data(), a.shape(0)), xr(b.data(), b.shape(0));
            t.tank->step(desired, xv, xr, dt);  // non-finite states: no change
            return t.tank->applied();
          },
          "desired"_a, "x"_a, "x_ref"_a, "dt"_a,
          "One tick: returns the impedance to apply (a copy). desired: a mpic.Impedance or (mass, damping, "
          "stiffness); x, x_ref: [pdot; p] or [pdot; p; f] (2m or 3m entries).")
      .def_prop_ro("applied", [](const PyEnergyTank& t) -> nb::object {
        return t.tank ? nb::cast(t.tank->applied()) : nb::none();
      }, "the impedance to apply (a copy; None before the first step without initial)")
      .def_prop_ro("energy", [](const PyEnergyTank& t) { return t.tank ? t.tank->energy() : t.energy; },
                   "tank energy [J]")
      .def_prop_ro("energy_min", [](const PyEnergyTank& t) { return t.energy_min; })
      .def_prop_ro("energy_max", [](const PyEnergyTank& t) { return t.energy_max; })
      .def_prop_ro("dim", [](const PyEnergyTank& t) { return t.tank ? t.tank->dim() : 0; })
      .def_prop_ro("limited", [](const PyEnergyTank& t) { return t.tank && t.tank->limited(); },
                   "the last step applied the change only in part")
      .def_prop_ro("fraction", [](const PyEnergyTank& t) { return t.tank ? t.tank->fraction() : 1.0; },
                   "the part of the desired M, K change applied at the last step (alpha)")
      .def_prop_ro("spent", [](const PyEnergyTank& t) { return t.tank ? t.tank->spent() : 0.0; },
                   "energy the last change took from the tank [J]")
      .def_prop_ro("filled", [](const PyEnergyTank& t) { return t.tank ? t.tank->filled() : 0.0; },
                   "energy the damping put in at the last step [J]")
      .def("reset",
           [](PyEnergyTank& t, double energy, nb::handle applied) {
             mpic::Impedance imp = impedance_arg(applied, nb::none(), nb::none());
             if (!t.tank) t.start(imp);
             t.tank->reset(energy, imp);
           },
           "energy"_a, "applied"_a, "Sets the tank energy [J] (clipped to [0, energy_max]) and the applied impedance.")
      .def_static(
          "stored_energy",
          [](const mpic::Impedance& imp, const VectorXd& x, const VectorXd& x_ref) {
            if (x.size() < 2 * imp.dim() || x_ref.size() != x.size())
              throw nb::value_error("x, x_ref: expected equal shapes of at least 2m entries");
            return mpic::EnergyTank::stored_energy(imp, x, x_ref);
          },
          "impedance"_a, "x"_a, "x_ref"_a, "1/2 edot' M_v edot + 1/2 e' K_v e with e = p_r - p [J].");
}

}  // namespace mpic_py
