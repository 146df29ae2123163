// mpic_bench: per-step cost of MPIC::update() in a closed loop on the task-space model.
//
// Scenario (the performance issue's anchor): the paper's 6-D problem with the Δu box,
// p_x ≥ −0.006, |v_x|, |v_y| ≤ 0.02 and a_y ≥ −0.4; 2,000 steps of the discrete model with a
// 5 N push in x and y, so constraints are active in most steps. The closed loop is run once
// with the default backend; every backend then solves that same sequence of problems alone
// (from a reset, warm-starting along the sequence), and its applied command is compared with
// qpOASES's. Output: one JSON object per line.
//
// Each backend replays the sequence --repeat times (the replays are checked to be identical);
// median / p99 / max are taken over the steps of the per-step fastest repetition, so
// that the machine's interruptions, which hit a step in one repetition and not in the others,
// do not count as the cost of the step. "single_pass" gives the same statistics over all
// repetitions' samples, interruptions included.
//
// Scenario "safety" (--scenario safety --polytope FILE): every safety limit on. The Δu box ±0.1,
// the speed polytope of FILE (one row per face: m direction entries, then the bound [m/s];
// `mpic bench --scenario safety` writes mpic.safety.reduced_speed_limits()), force_max
// (default 140 N on x, y, z), a reference p_r,i = 0.15 sin(ω t + φ_i) on x, y, z with
// ω = 0.94 / 0.15 rad/s (0.94 m/s peak per axis) and a 40 N push on x from t = 1 s to 1.5 s.
//
//   mpic_bench [--scenario box|safety] [--polytope FILE] [--force-max N]
//              [--horizons 5,10,20,50,100] [--dts 0.002,0.001] [--steps 2000] [--repeat 3]
//              [--no-qpoases] [--split-only] [--trace US] [--budget US]
//              [--budget-loop US,US,...] [--loop-only]   (the closed loops of budget_loop())
//              [--factorization null_space|range_space]   (our solver's QpFactorization)
//              [--cpu N] [--rt-priority N]   (the CPU it pins itself to, default 1; SCHED_FIFO at N
//              with mlockall and the stack prefaulted, as a real-time loop runs; default off)
#include "bench_common.hpp"

#include <mpic/mpic.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>
#ifdef __linux__
#include <sched.h>
#include <sys/mman.h>
#include <time.h>
#endif

namespace {

using bench::parse_list;
using bench::Stats;
using bench::stats;
using bench::impedance;
using bench::noise_probe;

// The scenario: limits, reference and push of the closed loop.
struct Scenario {
  bool safety = false;
  Eigen::MatrixXd directions;  // speed polytope rows (r × 6)
  Eigen::VectorXd speed_max;   // [m/s] per row
  double force_max = 140.0;    // [N] on x, y, z
};

mpic::Limits limits(const Scenario& sc) {
  mpic::Limits L(6);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  if (sc.safety) {
    L.set_velocity_directions(sc.directions, sc.speed_max);
    for (int i = 0; i < 3; ++i) L.force_max[i] = sc.force_max;
    return L;
  }
  L.position_min[0] = -0.006;
  L.velocity_min[0] = L.velocity_min[1] = -0.02;
  L.velocity_max[0] = L.velocity_max[1] = 0.02;
  L.acceleration_min[1] = -0.4;
  return L;
}

// Reference of stage j at time t: box scenario, rest at the origin; safety scenario,
// bench::safety_reference.
void reference(const Scenario& sc, double t, double dt, mpic::MpicInput& in) {
  if (!sc.safety) {
    in.x_ref.setZero();
    in.u_ref.setZero();
    return;
  }
  bench::safety_reference(6, t, dt, in.x_ref, in.u_ref);
}

// f_ext at step k (k < 0: warm-up).
void push(const Scenario& sc, int k, double dt, Eigen::VectorXd& x) {
  if (!sc.safety) {
    const bool on = k > 20 || k < 0;
    x[12] = on ? 5.0 : 0.0;  // f_x: the robot is pushed in −x (towards the position bound)
    x[13] = on ? 5.0 : 0.0;  // f_y: pushed in −y (the a_y bound)
    return;
  }
  const double t = k * dt;
  x[12] = (t >= 1.0 && t < 1.5) ? 40.0 : 0.0;
}

// The closed loop of the time-budget issue (--budget-loop US,US,...): the safety scenario's limits,
// H = 20, dt = 2 ms, p_r,i = 0.3 sin(π t + 2 i) on x, y, z (0.3 m at 0.5 Hz), a 40 N push on x at
// t = 1-1.3 s, 3,000 steps. Every controller drives its own loop (a cut changes the command, so
// no sequence is shared); per controller: cut steps, peak speed ‖ṗ_xyz‖, update() times over
// `repeat` runs. "cut path": a budget that ends every solve before its first iteration (the
// clock read itself is past it), so that each update is the checks and the safety QP alone.
// The calling thread's CPU time [s]: update()'s cost without the time the machine gave to other
// processes meanwhile (on a shared machine those interruptions dominate the wall-time maximum).
double thread_cpu_seconds() {
#ifdef __linux__
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
#else
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
#endif
}

struct LoopResult {
  std::vector<double> times;  // [µs], all runs
  std::vector<double> cpu;    // [µs] thread CPU time of each update, all runs
  int over = 0;               // updates past the budget + 20 µs (wall time)
  int over_stall = 0;         // of those, the ones whose thread CPU time is within the budget + 20 µs
                              // (the machine's interruption, not the code's cost)
  std::vector<double> run_max;  // each run's worst update [µs]
  int cut_min = 1 << 30, cut_max = 0, shifted = 0, safe = 0, relaxed = 0, fallback = 0;
  double peak_min = 1e300, peak_max = 0.0;
  // the thread CPU time of step k, least over the runs [µs]: a loop whose steps are the same
  // computation in every run (the cut path's: every solve cut at its first clock read, the
  // safety QP from a cold start) gives the code's own cost of each step, free of the
  // machine's interruptions unless one hits that step in every run
  std::vector<double> least;
};

LoopResult budget_loop(const Scenario& sc, bool coupled, const mpic::MpicSettings& s, int repeat, int steps) {
  LoopResult res;
  const mpic::Impedance imp = impedance(coupled);
  for (int rep = 0; rep < repeat; ++rep) {
    mpic::MPIC ctrl(imp, limits(sc), s);
    mpic::MpicInput in = ctrl.make_input();
    mpic::MpicOutput out = ctrl.make_output();
    const auto& A = ctrl.problem().model().A;
    const auto& B = ctrl.problem().model().B;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6), xn(18);
    int cut = 0;
    double peak = 0.0, worst = 0.0;
    for (int k = 0; k < steps; ++k) {
      const double t = k * s.dt;
      in.x_ref.setZero();
      in.u_ref.setZero();
      for (int j = 0; j < in.x_ref.rows(); ++j)
        for (int i = 0; i < 3; ++i) {
          const double a = 0.3, w = 3.14159265358979323846, ph = w * (t + j * s.dt) + 2.0 * i;
          in.x_ref(j, i) = a * w * std::cos(ph);
          in.x_ref(j, 6 + i) = a * std::sin(ph);
          in.u_ref(j, i) = -a * w * w * std::sin(ph);
        }
      x[12] = (t >= 1.0 && t < 1.3) ? 40.0 : 0.0;
      in.x0 = x;
      in.u_prev = u;
      const double c0 = thread_cpu_seconds();
      ctrl.update(in, out);
      res.cpu.push_back((thread_cpu_seconds() - c0) * 1e6);
      if (rep == 0)
        res.least.push_back(res.cpu.back());
      else
        res.least[k] = std::min(res.least[k], res.cpu.back());
      const double us = out.solve_time * 1e6;
      res.times.push_back(us);
      if (std::isfinite(s.max_solve_time) && us > s.max_solve_time * 1e6 + 20.0) {
        ++res.over;
        if (res.cpu.back() <= s.max_solve_time * 1e6 + 20.0) ++res.over_stall;
      }
      worst = std::max(worst, us);
      if (out.status == mpic::Status::kTimeLimit) {
        ++cut;
        if (rep == 0) {
          res.shifted += (out.flags & mpic::kFlagShiftedPlan) != 0;
          res.safe += (out.flags & mpic::kFlagSafeCut) != 0;
          res.relaxed += (out.flags & mpic::kFlagCutRelaxed) != 0;
          res.fallback += (out.flags & mpic::kFlagFallback) != 0;
        }
      }
      u = out.u;
      xn = A * x + B * u;
      x = xn;
      peak = std::max(peak, x.head(3).norm());
    }
    res.run_max.push_back(worst);
    res.cut_min = std::min(res.cut_min, cut);
    res.cut_max = std::max(res.cut_max, cut);
    res.peak_min = std::min(res.peak_min, peak);
    res.peak_max = std::max(res.peak_max, peak);
  }
  return res;
}

void print_loop(const char* impedance_name, const char* backend, double budget_us, const LoopResult& r) {
  const Stats st = stats(r.times), sc = stats(r.cpu);
  const double best_worst = *std::min_element(r.run_max.begin(), r.run_max.end());
  std::vector<double> sorted = r.cpu;
  std::sort(sorted.begin(), sorted.end());
  const double cpu_p999 = sorted[std::min(sorted.size() - 1, static_cast<size_t>(0.999 * (sorted.size() - 1) + 0.5))];
  std::vector<double> least = r.least;
  std::sort(least.begin(), least.end());
  const double least_p999 = least[std::min(least.size() - 1, static_cast<size_t>(0.999 * (least.size() - 1) + 0.5))];
  std::printf("{\"budget_loop\": {\"impedance\": \"%s\", \"backend\": \"%s\", \"budget_us\": %g, \"cut_min\": %d, "
              "\"cut_max\": %d, \"shifted\": %d, \"safe_cut\": %d, \"cut_relaxed\": %d, \"fallback\": %d, "
              "\"peak_min\": %.4f, \"peak_max\": %.4f, \"median_us\": %.2f, \"p99_us\": %.2f, \"max_us\": %.2f, "
              "\"best_run_max_us\": %.2f, \"cpu_median_us\": %.2f, \"cpu_p99_us\": %.2f, \"cpu_p999_us\": %.2f, "
              "\"cpu_max_us\": %.2f, \"least_p999_us\": %.2f, \"least_max_us\": %.2f, \"over_budget_20us\": %d, "
              "\"over_budget_20us_cpu_within\": %d, \"runs\": %d, \"steps\": %d}}\n",
              impedance_name, backend, budget_us, r.cut_min, r.cut_max, r.shifted, r.safe, r.relaxed, r.fallback,
              r.peak_min, r.peak_max, st.median, st.p99, st.max, best_worst, sc.median, sc.p99, cpu_p999, sc.max,
              least_p999, least.back(),
              r.over, r.over_stall, static_cast<int>(r.run_max.size()),
              static_cast<int>(r.times.size() / std::max<size_t>(1, r.run_max.size())));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> horizons = {5, 10, 20, 50, 100}, dts = {0.002, 0.001};
  int steps = 2000, repeat = 3;
  bool with_qpoases = true, split_only = false;
  double trace_us = -1;  // --trace T: print the steps slower than T µs (first backend)
  double budget_us = -1; // --budget B: MpicSettings::max_solve_time of our solver [µs]
  std::vector<double> loop_budgets;  // --budget-loop B,B,...: the closed loops of budget_loop()
  bool loop_only = false;            // --loop-only: no table of the replayed sequence
  Scenario sc;
  const char* polytope = nullptr;
  std::string scenario = "box";
  mpic::QpFactorization factorization = mpic::QpFactorization::kNullSpace;
  int pin_cpu = 1, rt_priority = 0;  // --cpu N, --rt-priority N
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--horizons") && i + 1 < argc) horizons = parse_list(argv[++i]);
    else if (!std::strcmp(argv[i], "--dts") && i + 1 < argc) dts = parse_list(argv[++i]);
    else if (!std::strcmp(argv[i], "--steps") && i + 1 < argc) steps = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--no-qpoases")) with_qpoases = false;
    else if (!std::strcmp(argv[i], "--trace") && i + 1 < argc) trace_us = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--budget") && i + 1 < argc) budget_us = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--budget-loop") && i + 1 < argc) loop_budgets = parse_list(argv[++i]);
    else if (!std::strcmp(argv[i], "--loop-only")) loop_only = true;
    else if (!std::strcmp(argv[i], "--cpu") && i + 1 < argc) pin_cpu = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--rt-priority") && i + 1 < argc) rt_priority = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--scenario") && i + 1 < argc) scenario = argv[++i];
    else if (!std::strcmp(argv[i], "--polytope") && i + 1 < argc) polytope = argv[++i];
    else if (!std::strcmp(argv[i], "--force-max") && i + 1 < argc) sc.force_max = std::atof(argv[++i]);
    else if (!std::strcmp(argv[i], "--factorization") && i + 1 < argc) {
      const std::string f = argv[++i];
      if (f == "null_space") factorization = mpic::QpFactorization::kNullSpace;
      else if (f == "range_space") factorization = mpic::QpFactorization::kRangeSpace;
      else {
        std::fprintf(stderr, "mpic_bench: --factorization must be null_space or range_space, got %s\n", f.c_str());
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--split-only")) split_only = with_qpoases = true, with_qpoases = false;
    else {
      std::fprintf(stderr, "usage: mpic_bench [--scenario box|safety] [--polytope FILE] [--force-max N] [--horizons 5,10,...] "
                           "[--dts 0.002,...] [--steps N] [--repeat R] [--no-qpoases] [--split-only] [--trace US] [--budget US] "
                           "[--factorization null_space|range_space] [--budget-loop US,US,...] [--loop-only]\n");
      return 2;
    }
  }
  if (scenario == "safety") {
    sc.safety = true;
    if (!polytope || !bench::read_polytope(polytope, sc.directions, sc.speed_max)) {
      std::fprintf(stderr, "mpic_bench: --scenario safety needs --polytope FILE (rows of 6 directions and a bound)\n");
      return 2;
    }
  } else if (scenario != "box") {
    std::fprintf(stderr, "mpic_bench: --scenario must be box or safety, got %s\n", scenario.c_str());
    return 2;
  }
  if (repeat < 1) {
    std::fprintf(stderr, "mpic_bench: --repeat must be >= 1\n");
    return 2;
  }
  if (steps < 10) {
    std::fprintf(stderr, "mpic_bench: --steps must be >= 10\n");
    return 2;
  }
  int cpu = -1;
#ifdef __linux__
  cpu_set_t set;
  CPU_ZERO(&set);
  if (pin_cpu >= 0 && pin_cpu < CPU_SETSIZE) CPU_SET(pin_cpu, &set);
  if (pin_cpu >= 0 && sched_setaffinity(0, sizeof(set), &set) == 0) cpu = pin_cpu;
  int rt = 0, locked = 0;
  if (rt_priority > 0) {
    sched_param sp{};
    sp.sched_priority = rt_priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0) rt = rt_priority;
    else std::fprintf(stderr, "mpic_bench: SCHED_FIFO %d refused: %s\n", rt_priority, std::strerror(errno));
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      locked = 1;
      volatile unsigned char stack[256 * 1024];  // prefault the stack (then locked)
      for (std::size_t k = 0; k < sizeof stack; k += 4096) stack[k] = 0;
    } else {
      std::fprintf(stderr, "mpic_bench: mlockall refused: %s\n", std::strerror(errno));
    }
  }
#else
  const int rt = 0, locked = 0;
#endif
  std::printf("{\"machine\": {\"cpu_affinity\": %d, \"rt_priority\": %d, \"mlock\": %d, \"noise_p99_over_median\": %.3f}}\n",
              cpu, rt, locked, noise_probe());
  std::fflush(stdout);

  if (!loop_budgets.empty()) {
    if (!sc.safety) {
      std::fprintf(stderr, "mpic_bench: --budget-loop needs --scenario safety\n");
      return 2;
    }
    const int loop_steps = 3000;
    for (bool coupled : {false, true}) {
      const char* name = coupled ? "coupled" : "diagonal";
      mpic::MpicSettings base;
      base.dt = 0.002;
      base.horizon = 20;
      base.factorization = factorization;
      print_loop(name, "dual_active_set", 0, budget_loop(sc, coupled, base, repeat, loop_steps));
      {
        mpic::MpicSettings w = base;
        w.soft_speed_first = false;  // the speed rows weighed by w1 like the other soft rows (before)
        print_loop(name, "dual_active_set_w1", 0, budget_loop(sc, coupled, w, repeat, loop_steps));
      }
      for (double b : loop_budgets) {
        mpic::MpicSettings s = base;
        s.max_solve_time = b * 1e-6;
        print_loop(name, "dual_active_set", b, budget_loop(sc, coupled, s, repeat, loop_steps));
      }
      {
        mpic::MpicSettings s = base;
        s.max_solve_time = 1e-9;  // every solve cut at once: the cost of the cut path
        print_loop(name, "dual_active_set_cut_path", 1e-3, budget_loop(sc, coupled, s, repeat, loop_steps));
      }
#ifdef MPIC_WITH_QPOASES
      if (with_qpoases) {
        mpic::MpicSettings q = base;
        q.backend = mpic::QpBackend::kQpOases;
        q.decouple = 0;
        q.max_iterations = 10000;
        print_loop(name, "qpoases", 0, budget_loop(sc, coupled, q, repeat, loop_steps));
        for (double b : loop_budgets) {
          mpic::MpicSettings s = q;
          s.max_solve_time = b * 1e-6;  // qpOASES's own cputime limit (QpOasesSolver::set_deadline)
          print_loop(name, "qpoases", b, budget_loop(sc, coupled, s, repeat, loop_steps));
        }
      }
#endif
    }
    if (loop_only) return 0;
  }

  for (double dt : dts)
    for (bool coupled : {false, true})
      if (!(split_only && coupled))
      for (double Hd : horizons) {
        const int H = static_cast<int>(Hd);
        const mpic::Impedance imp = impedance(coupled);
        struct Run {
          std::string name;
          mpic::MpicSettings s;
        };
        std::vector<Run> runs;
        mpic::MpicSettings base;
        base.dt = dt;
        base.horizon = H;
        base.soft_speed_first = false;  // the QP qpOASES and the peers solve: speed rows weighed by w1
        mpic::MpicSettings ours = base;
        ours.factorization = factorization;
        if (budget_us > 0) ours.max_solve_time = budget_us * 1e-6;
        // the polytope rows couple the axes: no per-axis split in the safety scenario
        runs.push_back({coupled || sc.safety ? "dual_active_set" : "dual_active_set_split", ours});
        if (!coupled && !split_only && !sc.safety) {
          mpic::MpicSettings c = base;
          c.decouple = 0;
          c.factorization = factorization;
          runs.push_back({"dual_active_set", c});
        }
#ifdef MPIC_WITH_QPOASES
        if (with_qpoases && (H <= 50 || (coupled == false && !sc.safety))) {
          mpic::MpicSettings q = base;
          q.backend = mpic::QpBackend::kQpOases;
          q.decouple = 0;
          q.max_iterations = 10000;
          runs.push_back({"qpoases", q});
        }
#endif
        std::vector<mpic::MPIC> ctrls;
        ctrls.reserve(runs.size());
        for (auto& r : runs) ctrls.emplace_back(imp, limits(sc), r.s);
        std::vector<mpic::MpicInput> ins;
        std::vector<mpic::MpicOutput> outs;
        for (auto& c : ctrls) {
          ins.push_back(c.make_input());
          outs.push_back(c.make_output());
        }
        const auto& A = ctrls[0].problem().model().A;
        const auto& B = ctrls[0].problem().model().B;
        // 1. The closed loop, driven by the first backend (the default): the sequence of problems
        //    (x0, u_{−1}) that every backend then solves.
        std::vector<Eigen::VectorXd> X, U;
        std::vector<mpic::RowMatrixXd> XR, UR;
        int active = 0;
        {
          Eigen::VectorXd x = Eigen::VectorXd::Zero(18), u = Eigen::VectorXd::Zero(6), xn(18);
          const int warmup = 100;
          for (int k = -warmup; k < steps; ++k) {
            push(sc, k, dt, x);
            reference(sc, std::max(k, 0) * dt, dt, ins[0]);
            ins[0].x0 = x;
            ins[0].u_prev = u;
            ctrls[0].update(ins[0], outs[0]);
            if (k >= 0) {
              X.push_back(x);
              U.push_back(u);
              XR.push_back(ins[0].x_ref);
              UR.push_back(ins[0].u_ref);
              if (outs[0].active_constraints > 0) ++active;
              if (trace_us >= 0 && outs[0].solve_time * 1e6 > trace_us)
                std::printf("{\"trace\": {\"H\": %d, \"step\": %d, \"us\": %.1f, \"iterations\": %d, \"active\": %d}}\n", H,
                            k, outs[0].solve_time * 1e6, outs[0].iterations, outs[0].active_constraints);
            }
            u = outs[0].u;
            xn = A * x + B * u;
            x = xn;
            if (k == -1) {  // the recorded run starts from rest after the warm-up
              x.setZero();
              u.setZero();
              ctrls[0].reset(u);
            }
          }
        }
        // 2. Each backend alone replays the sequence --repeat times from a reset (its warm start
        //    chain is that of the closed loop); times[c][rep][k], commands of repetition 0 kept.
        std::vector<std::vector<std::vector<double>>> times(ctrls.size(), std::vector<std::vector<double>>(repeat));
        std::vector<std::vector<Eigen::VectorXd>> cmd(ctrls.size());
        bool repeatable = true;
        std::vector<int> cut(ctrls.size(), 0), shifted(ctrls.size(), 0), max_it(ctrls.size(), 0);
        for (int rep = 0; rep < repeat; ++rep)
          for (size_t c = 0; c < ctrls.size(); ++c) {
            ctrls[c].reset(Eigen::VectorXd::Zero(6));
            for (int k = 0; k < steps; ++k) {
              ins[c].x0 = X[k];
              ins[c].u_prev = U[k];
              ins[c].x_ref = XR[k];
              ins[c].u_ref = UR[k];
              ctrls[c].update(ins[c], outs[c]);
              times[c][rep].push_back(outs[c].solve_time * 1e6);
              if (rep == 0) {
                cmd[c].push_back(outs[c].u);
                cut[c] += outs[c].status == mpic::Status::kTimeLimit;
                shifted[c] += (outs[c].flags & mpic::kFlagShiftedPlan) != 0;
                max_it[c] = std::max(max_it[c], outs[c].iterations);
              } else if (!(outs[c].u.array() == cmd[c][k].array()).all())
                repeatable = false;
            }
          }
        std::vector<double> maxdiff(ctrls.size(), -1.0);
        for (size_t c = 0; c < ctrls.size(); ++c)
          if (runs[c].name == "qpoases")
            for (size_t d = 0; d < ctrls.size(); ++d) {
              maxdiff[d] = 0.0;
              for (int k = 0; k < steps; ++k)
                maxdiff[d] = std::max(maxdiff[d], (cmd[d][k] - cmd[c][k]).cwiseAbs().maxCoeff());
            }
        // per step, the fastest of the repetitions: the cost of the computation itself, with
        // the interruptions of the machine (which hit a step in one repetition, not in all) removed
        std::vector<std::vector<double>> best(ctrls.size(), std::vector<double>(steps)), pooled(ctrls.size());
        for (size_t c = 0; c < ctrls.size(); ++c)
          for (int k = 0; k < steps; ++k) {
            double b = times[c][0][k];
            for (int rep = 0; rep < repeat; ++rep) {
              b = std::min(b, times[c][rep][k]);
              pooled[c].push_back(times[c][rep][k]);
            }
            best[c][k] = b;
          }
        int iq = -1;
        for (size_t c = 0; c < ctrls.size(); ++c)
          if (runs[c].name == "qpoases") iq = static_cast<int>(c);
        const Stats sq = iq >= 0 ? stats(best[iq]) : Stats{NAN, NAN, NAN};
        const Stats sq1 = iq >= 0 ? stats(pooled[iq]) : Stats{NAN, NAN, NAN};
        for (size_t c = 0; c < ctrls.size(); ++c) {
          const Stats st = stats(best[c]), s1 = stats(pooled[c]);
          std::printf(
              "{\"scenario\": \"%s\", \"rows\": %d, \"variables\": %d, \"time_limit_steps\": %d, \"shifted_steps\": %d, "
              "\"max_iterations\": %d, \"dt\": %g, \"H\": %d, \"impedance\": \"%s\", \"backend\": \"%s\", \"median_us\": %.3f, "
              "\"p99_us\": %.3f, \"max_us\": %.3f, \"median_ratio_to_qpoases\": %.4f, \"p99_ratio_to_qpoases\": %.4f, "
              "\"single_pass\": {\"median_us\": %.3f, \"p99_us\": %.3f, \"max_us\": %.3f, \"median_ratio_to_qpoases\": %.4f, "
              "\"p99_ratio_to_qpoases\": %.4f}, "
              "\"max_abs_du_vs_qpoases\": %.3e, \"active_fraction\": %.3f, \"steps\": %d, \"repeat\": %d, \"repeatable\": %s}\n",
              scenario.c_str(), ctrls[c].problem().n_rows(), ctrls[c].problem().n_var(), cut[c], shifted[c], max_it[c],
              dt, H, coupled ? "coupled" : "diagonal", runs[c].name.c_str(), st.median, st.p99, st.max,
              iq >= 0 ? st.median / sq.median : -1.0, iq >= 0 ? st.p99 / sq.p99 : -1.0, s1.median, s1.p99, s1.max,
              iq >= 0 ? s1.median / sq1.median : -1.0, iq >= 0 ? s1.p99 / sq1.p99 : -1.0, maxdiff[c],
              static_cast<double>(active) / steps, steps, repeat, repeatable ? "true" : "false");
          std::fflush(stdout);
        }
      }
  return 0;
}
