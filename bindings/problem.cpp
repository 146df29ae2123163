// Python binding of the condensed problem (include/mpic/mpc/condensed.hpp); part of mpic._core.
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

void bind_problem(nb::module_& mod) {
  // ------------------------------------------------------------------ condensed problem (eq. 18-25)
  nb::class_<mpic::ConstraintRow>(mod, "ConstraintRow")
      .def_prop_ro("kind", [](const mpic::ConstraintRow& r) {
        switch (r.kind) {
          case mpic::RowKind::kVelocity: return std::string("velocity");
          case mpic::RowKind::kPosition: return std::string("position");
          case mpic::RowKind::kAcceleration: return std::string("acceleration");
          case mpic::RowKind::kVelocityDirection: return std::string("velocity_direction");
        }
        return std::string("unknown");
      })
      .def_ro("axis", &mpic::ConstraintRow::axis)
      .def_ro("step", &mpic::ConstraintRow::step)
      .def_ro("slack", &mpic::ConstraintRow::slack)
      .def_ro("side", &mpic::ConstraintRow::side)
      .def_ro("scale", &mpic::ConstraintRow::scale)
      .def_ro("slack_unit", &mpic::ConstraintRow::slack_unit);

  nb::class_<mpic::CondensedProblem>(mod, "CondensedProblem", "The condensed QP of eq. 19-25, built at setup.")
      .def_prop_ro("m", &mpic::CondensedProblem::m)
      .def_prop_ro("horizon", &mpic::CondensedProblem::horizon)
      .def_prop_ro("n_du", &mpic::CondensedProblem::n_du)
      .def_prop_ro("n_slack", &mpic::CondensedProblem::n_slack)
      .def_prop_ro("n_var", &mpic::CondensedProblem::n_var)
      .def_prop_ro("n_rows", &mpic::CondensedProblem::n_rows)
      .def_prop_ro("theta_dim", &mpic::CondensedProblem::theta_dim)
      .def_prop_ro("K", [](const mpic::CondensedProblem& p) { return MatrixXd(p.K()); })
      .def_prop_ro("R", [](const mpic::CondensedProblem& p) { return MatrixXd(p.R()); })
      .def_prop_ro("A", [](const mpic::CondensedProblem& p) { return MatrixXd(p.model().A); })
      .def_prop_ro("B", [](const mpic::CondensedProblem& p) { return MatrixXd(p.model().B); })
      .def_prop_ro("Sx", [](const mpic::CondensedProblem& p) { return MatrixXd(p.Sx()); })
      .def_prop_ro("Su", [](const mpic::CondensedProblem& p) { return MatrixXd(p.Su()); })
      .def_prop_ro("Sdu", [](const mpic::CondensedProblem& p) { return MatrixXd(p.Sdu()); })
      .def_prop_ro("T", [](const mpic::CondensedProblem& p) { return MatrixXd(p.T()); })
      .def_prop_ro("Gamma", [](const mpic::CondensedProblem& p) { return MatrixXd(p.Gamma()); })
      .def_prop_ro("Hess", [](const mpic::CondensedProblem& p) { return MatrixXd(p.Hess()); }, "calligraphic H (eq. 22)")
      .def_prop_ro("F", [](const mpic::CondensedProblem& p) { return MatrixXd(p.F()); }, "calligraphic F (eq. 22)")
      .def_prop_ro("unconstrained_gain", [](const mpic::CondensedProblem& p) { return MatrixXd(p.unconstrained_gain()); },
                   "first-move gain of eq. 24: du_0 = gain @ theta")
      .def_prop_ro("P", [](const mpic::CondensedProblem& p) { return MatrixXd(p.P()); })
      .def_prop_ro("G", [](const mpic::CondensedProblem& p) { return MatrixXd(p.G()); })
      .def_prop_ro("rows", [](const mpic::CondensedProblem& p) { return p.rows(); })
      .def("theta",
           [](const mpic::CondensedProblem& p, nb::handle x0, nb::handle u_prev, nb::handle x_ref, nb::handle u_ref) {
             const ProblemInputs in(p, x0, u_prev, x_ref, u_ref);
             return p.theta(in.x0, in.u_prev, in.x_ref, in.u_ref);
           },
           "x0"_a, "u_prev"_a, "x_ref"_a, "u_ref"_a, "theta = [x0; u_prev; rho] of eq. 18")
      .def("unconstrained_point",
           [](const mpic::CondensedProblem& p, nb::handle x0, nb::handle u_prev, nb::handle x_ref, nb::handle u_ref) {
             const ProblemInputs in(p, x0, u_prev, x_ref, u_ref);
             VectorXd z(p.n_var());
             p.unconstrained_point(in.x0, in.u_prev, in.x_ref, in.u_ref, z);
             return z;
           },
           "x0"_a, "u_prev"_a, "x_ref"_a, "u_ref"_a,
           "The QP's unconstrained minimizer -P^-1 q, computed as the impedance-law rollout -Gamma^-1 c (eq. 24).")
      .def("qp",
           [](const mpic::CondensedProblem& p, nb::handle x0, nb::handle u_prev, nb::handle x_ref, nb::handle u_ref) {
             const int nv = p.n_var(), nr = p.n_rows();
             const ProblemInputs in(p, x0, u_prev, x_ref, u_ref);
             VectorXd c(p.n_du()), q(nv), lb(nv), ub(nv), lbA(nr), ubA(nr);
             p.residual_offset(in.x0, in.u_prev, in.x_ref, in.u_ref, c);
             p.linear_term(c, q);
             p.bounds(in.x0, in.u_prev, lb, ub, lbA, ubA);
             nb::dict d;
             d["P"] = MatrixXd(p.P());
             d["q"] = q;
             d["G"] = MatrixXd(p.G());
             d["lb"] = lb;
             d["ub"] = ub;
             d["lbA"] = lbA;
             d["ubA"] = ubA;
             return d;
           },
           "x0"_a, "u_prev"_a, "x_ref"_a, "u_ref"_a,
           "The QP handed to the backend: min 1/2 z'Pz + q'z, lb <= z <= ub, lbA <= G z <= ubA.");
}

}  // namespace mpic_py
