// The pieces the benchmark drivers share: list parsing, order statistics, the impedances and
// the speed polytope of the scenarios, and a probe of the machine's timing noise.
#pragma once

#include <mpic/mpic.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

namespace bench {

inline std::vector<double> parse_list(const char* s) {
  std::vector<double> v;
  std::string str(s);
  size_t pos = 0;
  while (pos < str.size()) {
    size_t e = str.find(',', pos);
    if (e == std::string::npos) e = str.size();
    v.push_back(std::atof(str.substr(pos, e - pos).c_str()));
    pos = e + 1;
  }
  return v;
}

struct Stats {
  double median, p99, max;
};

inline Stats stats(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  auto q = [&](double p) { return t[std::min(t.size() - 1, static_cast<size_t>(p * (t.size() - 1) + 0.5))]; };
  return {q(0.5), q(0.99), t.back()};
}

inline mpic::Impedance impedance(bool coupled) {
  Eigen::VectorXd M(6), D(6), K(6);
  M << 5, 5, 5, 2, 2, 2;
  D << 77.5, 77.5, 31.6, 63.2, 63.2, 63.2;
  K << 300, 300, 50, 500, 500, 500;
  if (!coupled) return mpic::Impedance::diagonal(M, D, K);
  // the same eigenvalues in a rotated frame: a full, coupled SPD impedance
  std::mt19937 rng(3);
  std::normal_distribution<double> N(0, 1);
  Eigen::MatrixXd A(6, 6);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) A(i, j) = N(rng);
  Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(A).householderQ();
  Eigen::MatrixXd Mf = Q * M.asDiagonal() * Q.transpose(), Df = Q * D.asDiagonal() * Q.transpose(),
                  Kf = Q * K.asDiagonal() * Q.transpose();
  return mpic::Impedance(Mf, Df, Kf);
}

// The reference of the safety scenario at stage j of an update at time t: p_r,i = a sin(ω (t + j dt)
// + 2 i) on x, y, z (a = 0.15 m, a ω = 0.94 m/s peak per axis); x_ref rows are [ṗ_r; p_r; 0] of
// dimension 3m, u_ref rows p̈_r of dimension m.
inline void safety_reference(int m, double t, double dt, mpic::RowMatrixXd& x_ref, mpic::RowMatrixXd& u_ref) {
  x_ref.setZero();
  u_ref.setZero();
  const double a = 0.15, w = 0.94 / a;
  for (int j = 0; j < x_ref.rows(); ++j)
    for (int i = 0; i < 3; ++i) {
      const double ph = w * (t + j * dt) + 2.0 * i;
      x_ref(j, i) = a * w * std::cos(ph);        // ṗ_r [m/s]
      x_ref(j, m + i) = a * std::sin(ph);        // p_r [m]
      u_ref(j, i) = -a * w * w * std::sin(ph);   // p̈_r [m/s²]
    }
}

// The speed polytope file of `mpic bench --scenario safety`: one row per face, six direction
// entries, then the bound [m/s].
inline bool read_polytope(const char* path, Eigen::MatrixXd& directions, Eigen::VectorXd& speed_max) {
  std::FILE* f = std::fopen(path, "r");
  if (!f) return false;
  std::vector<double> v;
  double d;
  while (std::fscanf(f, "%lf", &d) == 1) v.push_back(d);
  std::fclose(f);
  if (v.empty() || v.size() % 7 != 0) return false;
  const int r = static_cast<int>(v.size() / 7);
  directions.resize(r, 6);
  speed_max.resize(r);
  for (int j = 0; j < r; ++j) {
    for (int i = 0; i < 6; ++i) directions(j, i) = v[7 * j + i];
    speed_max[j] = v[7 * j + 6];
  }
  return true;
}

inline double noise_probe() {
  // the same small workload 300 times: (p99 − median) / median of its wall time
  Eigen::MatrixXd A = Eigen::MatrixXd::Random(40, 40);
  Eigen::VectorXd x = Eigen::VectorXd::Random(40), y(40);
  std::vector<double> t;
  for (int r = 0; r < 300; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < 200; ++k) {
      y.noalias() = A * x;
      x = y.normalized();
    }
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  Stats s = stats(t);
  return (s.p99 - s.median) / s.median;
}

}  // namespace bench
