// mpic_stage_ipm_probe: the stage-structured route of the real-time issue, measured.
//
// The safety scenario's QPs that carry the speed polytope: the x, y, z group of the diagonal
// impedance (m = 3; rx, ry, rz are QPs of their own without speed rows) and the coupled 6-D QP.
// The closed loop of `mpic_bench --scenario safety` (Δu box ±0.1, the polytope of FILE, a
// reference at 0.94 m/s per axis, a 40 N push on x from t = 1 s to 1.5 s) is run by the library
// (MPIC::update, the dual active-set solver), and the recorded QPs are then solved again by the
// Riccati interior-point method of stage_ipm.hpp (cold start, as interior-point methods run).
// The force limit is off: it shapes the reference before the QP, and with it a step's QP would
// depend on the controller's shaped reference, which this driver does not see.
//
// Each solver replays the sequence --repeat times; median / p99 / max are over the steps of the
// per-step fastest repetition (as mpic_bench). Output: one JSON object per line with both
// solvers' statistics [µs], the interior-point iterations (median, max), its time per iteration
// (median over steps) and the largest difference of the applied command u_0.
//
//   mpic_stage_ipm_probe --polytope FILE [--horizons 20,50,100] [--dts 0.002,0.001] [--steps 2000]
//                        [--repeat 3] [--trace]
#include "bench_common.hpp"
#include "stage_ipm.hpp"

#include <mpic/mpic.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>
#ifdef __linux__
#include <sched.h>
#endif

namespace {

struct Case {
  double dt;
  int H, steps, repeat;
  Eigen::MatrixXd directions;  // r × 6
  Eigen::VectorXd speed_max;   // [m/s]
  bool trace = false;          // print the iterations of the steps that did not converge
};

template <int M>
int run(const Case& c) {
  const mpic::Impedance imp6 = bench::impedance(M == 6);
  const mpic::Impedance imp = M == 6 ? imp6
                                     : mpic::Impedance::diagonal(imp6.mass().diagonal().head(M), imp6.damping().diagonal().head(M),
                                                                 imp6.stiffness().diagonal().head(M));
  mpic::Limits lim(M);
  lim.delta_u_min.setConstant(-0.1);
  lim.delta_u_max.setConstant(0.1);
  if (M < 6 && c.directions.rightCols(6 - M).cwiseAbs().maxCoeff() > 0) {
    std::fprintf(stderr, "mpic_stage_ipm_probe: the polytope has rotational entries; the x, y, z group needs none\n");
    return 2;
  }
  lim.set_velocity_directions(c.directions.leftCols(M), c.speed_max);
  mpic::MpicSettings s;
  s.dt = c.dt;
  s.horizon = c.H;
  s.soft_speed_first = false;  // the w1-weighed soft QP, the one the interior-point method solves
  mpic::MPIC ctrl(imp, lim, s);
  probe::StageIpm<M> ipm;
  ipm.setup(ctrl.problem());
  mpic::MpicInput in = ctrl.make_input();
  mpic::MpicOutput out = ctrl.make_output();
  const auto& A = ctrl.problem().model().A;
  const auto& B = ctrl.problem().model().B;
  // 1. the closed loop of the library: the recorded QPs (x0, u_{−1}, x_ref, u_ref)
  std::vector<Eigen::VectorXd> X, U;
  std::vector<mpic::RowMatrixXd> XR, UR;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3 * M), u = Eigen::VectorXd::Zero(M);
  for (int k = -100; k < c.steps; ++k) {
    const double t = std::max(k, 0) * c.dt;
    x[2 * M] = (t >= 1.0 && t < 1.5) ? 40.0 : 0.0;  // f_x [N]
    bench::safety_reference(M, t, c.dt, in.x_ref, in.u_ref);
    in.x0 = x;
    in.u_prev = u;
    ctrl.update(in, out);
    if (k >= 0) {
      X.push_back(x), U.push_back(u), XR.push_back(in.x_ref), UR.push_back(in.u_ref);
    }
    u = out.u;
    x = A * x + B * u;
    if (k == -1) {
      x.setZero(), u.setZero();
      ctrl.reset(u);
    }
  }
  // 2. both solvers replay the sequence
  const int n = c.steps;
  std::vector<double> best_lib(n, 1e300), best_ipm(n, 1e300), per_it(n);
  std::vector<double> its(n);
  std::vector<Eigen::VectorXd> cmd(n);
  Eigen::VectorXd du(M * c.H);
  double maxdiff = 0.0;
  int not_converged = 0, not_optimal = 0;
  for (int rep = 0; rep < c.repeat; ++rep) {
    ctrl.reset(Eigen::VectorXd::Zero(M));
    for (int k = 0; k < n; ++k) {
      in.x0 = X[k], in.u_prev = U[k], in.x_ref = XR[k], in.u_ref = UR[k];
      ctrl.update(in, out);
      best_lib[k] = std::min(best_lib[k], out.solve_time * 1e6);
      if (rep == 0) {
        cmd[k] = out.u;
        not_optimal += !(out.status == mpic::Status::kOptimal || out.status == mpic::Status::kSoftConstraintsRelaxed);
      }
    }
    for (int k = 0; k < n; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      const probe::StageIpmInfo info = ipm.solve(X[k], U[k], XR[k], UR[k], du);
      const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      if (us < best_ipm[k]) {
        best_ipm[k] = us;
        per_it[k] = us / std::max(1, info.iterations);
      }
      if (rep == 0) {
        its[k] = info.iterations;
        not_converged += !info.converged;
        maxdiff = std::max(maxdiff, (U[k] + du.head(M) - cmd[k]).cwiseAbs().maxCoeff());
        if (c.trace && !info.converged) {  // its iterations again, printed
          std::printf("{\"not_converged_step\": %d}\n", k);
          ipm.settings().trace = stdout;
          ipm.solve(X[k], U[k], XR[k], UR[k], du);
          ipm.settings().trace = nullptr;
        }
      }
    }
  }
  const bench::Stats sl = bench::stats(best_lib), si = bench::stats(best_ipm), sit = bench::stats(its),
                     spi = bench::stats(per_it);
  std::printf(
      "{\"qp\": \"%s\", \"m\": %d, \"dt\": %g, \"H\": %d, \"rows\": %d, \"variables\": %d, "
      "\"dual_active_set\": {\"median_us\": %.2f, \"p99_us\": %.2f, \"max_us\": %.2f}, "
      "\"riccati_ipm\": {\"median_us\": %.2f, \"p99_us\": %.2f, \"max_us\": %.2f, \"iterations_median\": %.0f, "
      "\"iterations_max\": %.0f, \"us_per_iteration_median\": %.2f, \"not_converged\": %d}, "
      "\"median_ratio_ipm_to_ours\": %.2f, \"p99_ratio_ipm_to_ours\": %.2f, \"max_abs_du0_diff\": %.2e, "
      "\"library_steps_not_optimal\": %d, \"steps\": %d, \"repeat\": %d}\n",
      M == 6 ? "coupled" : "xyz_group", M, c.dt, c.H, ctrl.problem().n_rows(), ctrl.problem().n_var(), sl.median, sl.p99,
      sl.max, si.median, si.p99, si.max, sit.median, sit.max, spi.median, not_converged, si.median / sl.median,
      si.p99 / sl.p99, maxdiff, not_optimal, n, c.repeat);
  std::fflush(stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> horizons = {20, 50, 100}, dts = {0.002, 0.001};
  Case c{0.002, 20, 2000, 3, {}, {}, false};
  const char* polytope = nullptr;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--horizons") && i + 1 < argc) horizons = bench::parse_list(argv[++i]);
    else if (!std::strcmp(argv[i], "--dts") && i + 1 < argc) dts = bench::parse_list(argv[++i]);
    else if (!std::strcmp(argv[i], "--steps") && i + 1 < argc) c.steps = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) c.repeat = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--polytope") && i + 1 < argc) polytope = argv[++i];
    else if (!std::strcmp(argv[i], "--trace")) c.trace = true;
    else {
      std::fprintf(stderr, "usage: mpic_stage_ipm_probe --polytope FILE [--horizons 20,50,100] [--dts 0.002,0.001] "
                           "[--steps N] [--repeat R] [--trace]\n");
      return 2;
    }
  }
  if (!polytope || !bench::read_polytope(polytope, c.directions, c.speed_max)) {
    std::fprintf(stderr, "mpic_stage_ipm_probe: --polytope FILE is needed (rows of 6 directions and a bound; "
                         "python -c \"from mpic.experiments.bench import write_polytope; write_polytope('FILE')\")\n");
    return 2;
  }
  if (c.repeat < 1 || c.steps < 10) {
    std::fprintf(stderr, "mpic_stage_ipm_probe: --repeat must be >= 1 and --steps >= 10\n");
    return 2;
  }
#ifdef __linux__
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(1, &set);
  const int cpu = sched_setaffinity(0, sizeof(set), &set) == 0 ? 1 : -1;
#else
  const int cpu = -1;
#endif
  std::printf("{\"machine\": {\"cpu_affinity\": %d, \"noise_p99_over_median\": %.3f}}\n", cpu, bench::noise_probe());
  for (double dt : dts)
    for (int M : {3, 6})
      for (double Hd : horizons) {
        c.dt = dt;
        c.H = static_cast<int>(Hd);
        try {
          const int rc = M == 3 ? run<3>(c) : run<6>(c);
          if (rc) return rc;
        } catch (const std::exception& e) {  // a setup the library rejects (e.g. H < 1)
          std::fprintf(stderr, "mpic_stage_ipm_probe: dt = %g, H = %d: %s\n", dt, c.H, e.what());
          return 2;
        }
      }
  return 0;
}
