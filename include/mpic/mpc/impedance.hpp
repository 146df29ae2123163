// mpic: the target impedance M_v, D_v, K_v (paper eq. 5) and its state-feedback gain (eq. 11).
#pragma once

#include <Eigen/Dense>
#include <string>

namespace mpic {

/// Target impedance of paper eq. 5:
///   M_v (p̈_r − p̈) + D_v (ṗ_r − ṗ) + K_v (p_r − p) = f_ext,
/// where f_ext is the wrench the end effector exerts ON the environment (eq. 1: the robot
/// feels −f_ext). Pushing into a wall in +x thus gives f_x > 0 and, in steady state,
/// p_x = p_r,x − f_x / K_v,x: the robot yields against its own push.
///
/// The constructor validates (symmetric positive definite, finite, sizes 1..6) and throws
/// std::invalid_argument naming the parameter, index and reason. The only change after
/// construction is assign(), which keeps the dimension and allocates nothing (online
/// impedance: MPIC::set_impedance, EnergyTank).
class Impedance {
 public:
  /// Diagonal impedance from length-m vectors (virtual mass [kg], damping [N s/m], stiffness [N/m]).
  static Impedance diagonal(const Eigen::VectorXd& mass, const Eigen::VectorXd& damping,
                            const Eigen::VectorXd& stiffness);
  /// Full SPD m×m matrices.
  Impedance(const Eigen::MatrixXd& mass, const Eigen::MatrixXd& damping,
            const Eigen::MatrixXd& stiffness);

  int dim() const { return m_; }                    ///< task dimension m
  const Eigen::MatrixXd& mass() const { return M_; }       ///< M_v [kg]
  const Eigen::MatrixXd& damping() const { return D_; }    ///< D_v [N s/m]
  const Eigen::MatrixXd& stiffness() const { return K_; }  ///< K_v [N/m]
  /// K = M_v⁻¹ [D_v  K_v  I_m] ∈ R^{m×3m}  (eq. 11)
  const Eigen::MatrixXd& gain() const { return gain_; }
  /// True when M_v, D_v, K_v are all diagonal (the QP then splits per axis).
  bool is_diagonal() const { return diagonal_; }

  /// In place, same dimension m, allocation-free and noexcept: takes M_v, D_v, K_v (m×m each)
  /// and recomputes the gain (eq. 11). Returns false and leaves *this unchanged when a size
  /// differs or a matrix is not finite, symmetric (relative 1e-9) and positive definite.
  bool assign(const Eigen::Ref<const Eigen::MatrixXd>& mass, const Eigen::Ref<const Eigen::MatrixXd>& damping,
              const Eigen::Ref<const Eigen::MatrixXd>& stiffness) noexcept;
  /// assign() from another impedance of the same dimension.
  bool assign(const Impedance& other) noexcept { return assign(other.M_, other.D_, other.K_); }
  /// Why assign() or the constructor would reject these matrices ("" when they are valid);
  /// allocates (setup-time messages).
  static std::string check(const Eigen::MatrixXd& mass, const Eigen::MatrixXd& damping,
                           const Eigen::MatrixXd& stiffness, int m);

 private:
  int m_;
  Eigen::MatrixXd M_, D_, K_, gain_;
  bool diagonal_;
};

}  // namespace mpic
