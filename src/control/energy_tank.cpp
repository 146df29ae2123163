#include "mpic/control/energy_tank.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "qp/dense_kernels.hpp"
#include "validate.hpp"

namespace mpic {

EnergyTank::EnergyTank(double energy, double energy_min, double energy_max, const Impedance& initial)
    : energy_(energy), energy_min_(energy_min), energy_max_(energy_max), applied_(initial) {
  if (!std::isfinite(energy_min) || energy_min < 0.0)
    detail::fail("energy_min: must be finite and >= 0 [J], got " + detail::num(energy_min));
  if (std::isnan(energy_max) || energy_max < energy_min)
    detail::fail("energy_max: must be >= energy_min (" + detail::num(energy_min) + " J), got " + detail::num(energy_max));
  if (!std::isfinite(energy)) detail::fail("energy: must be finite [J], got " + detail::num(energy));
  if (energy < energy_min)
    detail::fail("energy: must be >= energy_min (" + detail::num(energy_min) + " J), got " + detail::num(energy));
  if (energy > energy_max)
    detail::fail("energy: must be <= energy_max (" + detail::num(energy_max) + " J), got " + detail::num(energy));
  const int m = initial.dim();
  M_.setZero(m, m);
  K_.setZero(m, m);
  U_.setZero(m, m);
  e_.setZero(m);
  ed_.setZero(m);
  acc_.setZero(m);
  w_.setZero(m);
}

void EnergyTank::reset(double energy, const Impedance& applied) {
  if (applied.dim() != applied_.dim())
    detail::fail("applied: dimension " + std::to_string(applied.dim()) + ", the tank has m = " +
                 std::to_string(applied_.dim()));
  if (!std::isfinite(energy)) detail::fail("energy: must be finite [J], got " + detail::num(energy));
  energy_ = std::min(std::max(energy, 0.0), energy_max_);
  applied_.assign(applied);
  limited_ = false;
  alpha_ = 1.0;
  spent_ = filled_ = 0.0;
}

double EnergyTank::stored_energy(const Impedance& imp, const Eigen::Ref<const Eigen::VectorXd>& x,
                                 const Eigen::Ref<const Eigen::VectorXd>& x_ref) noexcept {
  const int m = imp.dim();
  if (x.size() < 2 * m || x_ref.size() < 2 * m) return std::numeric_limits<double>::quiet_NaN();
  double s = 0.0;  // ½ ėᵀ M_v ė + ½ eᵀ K_v e, ė = ṗ_r − ṗ, e = p_r − p
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      const double edi = x_ref[i] - x[i], edj = x_ref[j] - x[j];
      const double ei = x_ref[m + i] - x[m + i], ej = x_ref[m + j] - x[m + j];
      s += 0.5 * (edi * imp.mass()(i, j) * edj + ei * imp.stiffness()(i, j) * ej);
    }
  return s;
}

bool EnergyTank::step(const Impedance& desired, const Eigen::Ref<const Eigen::VectorXd>& x,
                      const Eigen::Ref<const Eigen::VectorXd>& x_ref, double dt) noexcept {
  const int m = applied_.dim();
  if (desired.dim() != m) return false;
  if (!(x.size() == 2 * m || x.size() == 3 * m) || x_ref.size() != x.size()) return false;
  if (!(dt > 0.0) || !std::isfinite(dt)) return false;
  for (int i = 0; i < 2 * m; ++i)
    if (!std::isfinite(x[i]) || !std::isfinite(x_ref[i])) return false;
  for (int i = 0; i < m; ++i) {
    ed_[i] = x_ref[i] - x[i];          // ė = ṗ_r − ṗ
    e_[i] = x_ref[m + i] - x[m + i];   // e = p_r − p
  }
  // 1. spend: ΔS(1) of the full change; ΔS(α) = α ΔS(1) (M, K interpolate linearly)
  const Eigen::MatrixXd &Mo = applied_.mass(), &Ko = applied_.stiffness();
  auto quad = [this](const Eigen::MatrixXd& A, const Eigen::VectorXd& v) {  // vᵀ A v, no temporary
    w_.noalias() = A * v;
    return v.dot(w_);
  };
  const double ds1 = 0.5 * (quad(desired.stiffness(), e_) - quad(Ko, e_)) +
                     0.5 * (quad(desired.mass(), ed_) - quad(Mo, ed_));
  double alpha = 1.0;
  if (ds1 > 0.0 && energy_ - ds1 < energy_min_) alpha = std::max(0.0, (energy_ - energy_min_) / ds1);
  if (!std::isfinite(ds1)) alpha = 0.0;
  if (alpha >= 1.0) {
    if (!applied_.assign(desired)) return false;
  } else {
    M_ = Mo + alpha * (desired.mass() - Mo);
    K_ = Ko + alpha * (desired.stiffness() - Ko);
    if (!applied_.assign(M_, desired.damping(), K_)) return false;
  }
  alpha_ = alpha;
  limited_ = alpha < 1.0;
  spent_ = alpha >= 1.0 ? ds1 : alpha * ds1;
  energy_ -= spent_;
  if (limited_) energy_ = std::max(energy_, energy_min_);  // α was chosen to land on energy_min (round-off)
  // 2. fill: S(ξ) − S(Φ ξ) under the applied impedance (one tick of the sampled loop, f = 0)
  const Eigen::MatrixXd &M = applied_.mass(), &D = applied_.damping(), &K = applied_.stiffness();
  const double s0 = 0.5 * quad(M, ed_) + 0.5 * quad(K, e_);
  w_.noalias() = D * ed_;
  w_.noalias() += K * e_;
  if (!detail::cholesky_upper(U_, M)) return true;  // cannot happen (M_v is SPD)
  acc_ = w_;
  detail::cholesky_solve_upper(U_, acc_);
  acc_ = -acc_;  // ë = −M_v⁻¹(D_v ė + K_v e)
  w_ = e_ + dt * ed_ + (0.5 * dt * dt) * acc_;  // e'
  e_ = w_;
  ed_ += dt * acc_;                              // ė'
  const double s1 = 0.5 * quad(M, ed_) + 0.5 * quad(K, e_);
  filled_ = s0 - s1;
  const double before = energy_;
  energy_ = std::min(energy_ + filled_, energy_max_);
  filled_ = energy_ - before;
  return true;
}

}  // namespace mpic
