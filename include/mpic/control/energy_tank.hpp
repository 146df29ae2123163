// mpic: an energy tank that keeps online impedance changes passive (beyond the paper, whose
// conclusion names online adaptation of the impedance as future work).
//
// Ferraguti, Secchi, Fantuzzi, "A tank-based approach to impedance control with variable
// stiffness", ICRA 2013: the damping of the impedance (eq. 5) dissipates energy into a virtual
// tank, and a change of stiffness (or inertia) may only spend what the tank holds. Here in the
// discrete form of the sampled loop, with e = p_r − p, ė = ṗ_r − ṗ and the stored energy of
// eq. 5's virtual mass–spring,
//     S(M, K; ė, e) = ½ ėᵀ M_v ė + ½ eᵀ K_v e                                   [J]
// each tick, from the applied impedance A_old to the desired A_des:
//   1. spend:  ΔS(α) = ½ eᵀ (K − K_old) e + ½ ėᵀ (M − M_old) ė with M, K = old + α (des − old);
//      α = 1 unless the tank would fall below energy_min, then the largest α ∈ [0, 1] that
//      keeps it there (the change is applied only as far as the tank allows; D_v is applied as
//      desired: damping only dissipates). A change that releases energy (ΔS < 0) refills it.
//   2. fill:   the energy the damping dissipates over the coming tick under the applied
//      impedance, S(ξ) − S(Φ ξ), where Φ is one tick of the sampled impedance loop (eq. 6 on
//      the ZOH double integrator of eq. 13, f_ext = 0): ë = −M_v⁻¹(D_v ė + K_v e),
//      e' = e + dt ė + ½dt² ë, ė' = ė + dt ë. As dt → 0 this is dt · ėᵀ D_v ė, the dissipated
//      power; in the sampled loop it is exact, so that on the double integrator S + tank is
//      conserved to round-off (less what the cap energy_max discards). It is negative for the
//      few states where sampling injects more than D_v dissipates: then the tank pays for that.
//      Capped at energy_max.
// External work (f_ext) is not credited to the tank: a push cannot buy stiffness.
#pragma once

#include <Eigen/Dense>

#include "mpic/mpc/impedance.hpp"

namespace mpic {

class EnergyTank {
 public:
  /// energy, energy_min, energy_max [J]: 0 ≤ energy_min ≤ energy ≤ energy_max (energy_max may
  /// be +inf). initial: the impedance the controller applies now (sizes the tank; m = its
  /// dimension). Throws std::invalid_argument naming the parameter.
  EnergyTank(double energy, double energy_min, double energy_max, const Impedance& initial);

  /// One tick, no allocation, noexcept. desired: the impedance wanted now (dimension m).
  /// x, x_ref: the task state and its reference, [ṗ; p] or [ṗ; p; f] (2m or 3m entries, the
  /// layout of MpicInput::x0 and of a row of x_ref). dt [s] > 0: the control period.
  /// Returns false (nothing changes, not even the tank) on a wrong size, a non-finite entry or
  /// dt ≤ 0; otherwise applied() is the impedance to use for this tick.
  bool step(const Impedance& desired, const Eigen::Ref<const Eigen::VectorXd>& x,
            const Eigen::Ref<const Eigen::VectorXd>& x_ref, double dt) noexcept;

  const Impedance& applied() const { return applied_; }  ///< the impedance to apply
  double energy() const { return energy_; }              ///< tank energy [J]
  double energy_min() const { return energy_min_; }      ///< [J]
  double energy_max() const { return energy_max_; }      ///< [J]
  int dim() const { return applied_.dim(); }
  /// The last step applied the desired change only in part (fraction() < 1).
  bool limited() const { return limited_; }
  double fraction() const { return alpha_; }             ///< α of the last step
  double spent() const { return spent_; }                ///< ΔS(α) of the last step [J]
  double filled() const { return filled_; }              ///< energy put in by the last step [J]
  /// S(M, K; ė, e) of the header for an impedance and a state (x, x_ref as in step()).
  static double stored_energy(const Impedance& imp, const Eigen::Ref<const Eigen::VectorXd>& x,
                              const Eigen::Ref<const Eigen::VectorXd>& x_ref) noexcept;
  /// Sets the tank energy (clipped to [0, energy_max]) and the applied impedance.
  void reset(double energy, const Impedance& applied);

 private:
  double energy_, energy_min_, energy_max_;
  Impedance applied_;
  Eigen::MatrixXd M_, K_, U_;           // workspace m × m (interpolated M, K; Cholesky of M)
  Eigen::VectorXd e_, ed_, acc_, w_;    // workspace m
  bool limited_ = false;
  double alpha_ = 1.0, spent_ = 0.0, filled_ = 0.0;
};

}  // namespace mpic
