// Cost of an online impedance change (MPIC::set_impedance), against its peers in the same run:
// the update() it precedes, and a controller built anew (what a change cost before: it
// allocates and loses the warm start); plus the off-thread request (request_impedance: its
// build time on the requesting thread, and the ticks until update() uses it).
//
//   mpic_bench_online [--repeat N]       (prints one table; median / p99 / max in µs)
//
// Cases: the paper's diagonal impedance and limits (split path, m QPs of H variables) and a
// coupled (full SPD) 6-D impedance under the same limits (one QP of 6H variables), H = 5, 20, 50.
#include <mpic/mpic.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

struct Stats {
  double median, p99, max;
};

Stats stats(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  auto at = [&](double q) { return v[std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5))]; };
  return {at(0.5), at(0.99), v.back()};
}

Eigen::MatrixXd spd(std::mt19937& rng, double lo, double hi) {
  std::uniform_real_distribution<double> U(-1, 1), E(lo, hi);
  Eigen::MatrixXd A(6, 6);
  for (int i = 0; i < 36; ++i) A(i % 6, i / 6) = U(rng);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(A);
  Eigen::MatrixXd Q = qr.householderQ();
  Eigen::VectorXd ev(6);
  for (int i = 0; i < 6; ++i) ev[i] = E(rng);
  return Q * ev.asDiagonal() * Q.transpose();
}

mpic::Limits paper_limits() {
  mpic::Limits L(6);
  L.delta_u_min.setConstant(-0.1);
  L.delta_u_max.setConstant(0.1);
  L.position_min[0] = -0.006;
  L.velocity_max[0] = 0.02;
  L.velocity_max[1] = 0.02;
  L.acceleration_min[1] = -0.4;
  return L;
}

std::vector<mpic::Impedance> impedances(bool coupled, std::mt19937& rng, int n) {
  std::vector<mpic::Impedance> v;
  std::uniform_real_distribution<double> Mv(2, 8), Dv(30, 90), Kv(100, 600);
  for (int i = 0; i < n; ++i) {
    if (coupled) {
      v.emplace_back(spd(rng, 2, 8), spd(rng, 30, 90), spd(rng, 100, 600));
    } else {
      Eigen::VectorXd M(6), D(6), K(6);
      for (int j = 0; j < 6; ++j) M[j] = Mv(rng), D[j] = Dv(rng), K[j] = Kv(rng);
      v.push_back(mpic::Impedance::diagonal(M, D, K));
    }
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 200;
  for (int i = 1; i < argc; ++i)
    if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = std::max(5, std::atoi(argv[++i]));
  std::printf("online impedance change, µs (median / p99 / max over %d changes; one core)\n", repeat);
  std::printf("| path | H | set_impedance | update alone | set_impedance + update | new MPIC (allocates) | "
              "request_impedance (other thread) | ticks to apply |\n|---|---|---|---|---|---|---|---|\n");
  std::mt19937 rng(1);
  for (bool coupled : {false, true})
    for (int H : {5, 20, 50}) {
      const auto imps = impedances(coupled, rng, 8);
      mpic::MpicSettings s;
      s.horizon = H;
      mpic::MPIC ctrl(imps[0], paper_limits(), s);
      mpic::MpicInput in = ctrl.make_input();
      mpic::MpicOutput out = ctrl.make_output();
      Eigen::VectorXd xr = Eigen::VectorXd::Zero(18), ur = Eigen::VectorXd::Zero(6);
      xr[6] = 0.05;  // p_r,x 5 cm ahead: constraints active
      in.set_constant_reference(xr, ur);
      std::vector<double> t_set, t_upd, t_both, t_new, t_req;
      int late = 0;
      const int n_new = coupled && H >= 50 ? std::max(5, repeat / 20) : repeat;
      for (int k = 0; k < repeat; ++k) {
        const mpic::Impedance& imp = imps[k % imps.size()];
        auto t0 = Clock::now();
        ctrl.update(in, out);
        t_upd.push_back(us_since(t0));
        in.u_prev = out.u;
        t0 = Clock::now();
        ctrl.set_impedance(imp);
        t_set.push_back(us_since(t0));
        ctrl.update(in, out);
        t_both.push_back(us_since(t0));
        in.u_prev = out.u;
        if (k < n_new) {
          t0 = Clock::now();
          mpic::MPIC fresh(imp, paper_limits(), s);
          t_new.push_back(us_since(t0));
          t0 = Clock::now();
          ctrl.request_impedance(imps[(k + 1) % imps.size()]);
          t_req.push_back(us_since(t0));
          ctrl.update(in, out);  // the next tick swaps it in
          in.u_prev = out.u;
          late += ctrl.request_pending() ? 1 : 0;
        }
      }
      const Stats a = stats(t_set), b = stats(t_upd), c = stats(t_both), d = stats(t_new), e = stats(t_req);
      std::printf("| %s | %d | %.1f / %.1f / %.1f | %.1f / %.1f / %.1f | %.1f / %.1f / %.1f | %.0f / %.0f / %.0f | "
                  "%.0f / %.0f / %.0f | %s |\n",
                  coupled ? "coupled" : "split", H, a.median, a.p99, a.max, b.median, b.p99, b.max, c.median, c.p99,
                  c.max, d.median, d.p99, d.max, e.median, e.p99, e.max, late ? "2+" : "1");
    }
  return 0;
}
