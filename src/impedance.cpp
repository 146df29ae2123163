#include "mpic/impedance.hpp"

#include "validate.hpp"

namespace mpic {

using detail::fail;

static void check_dim(const Eigen::MatrixXd& M) {
  if (M.rows() < 1 || M.rows() > 6)
    fail("mass: task dimension m must be in 1..6, got " + std::to_string(M.rows()));
}

Impedance Impedance::diagonal(const Eigen::VectorXd& mass, const Eigen::VectorXd& damping,
                              const Eigen::VectorXd& stiffness) {
  const Eigen::Index m = mass.size();
  if (m < 1 || m > 6) fail("mass: task dimension m must be in 1..6, got " + std::to_string(m));
  detail::check_size("damping", damping.size(), m);
  detail::check_size("stiffness", stiffness.size(), m);
  const Eigen::VectorXd* vs[3] = {&mass, &damping, &stiffness};
  const char* names[3] = {"mass", "damping", "stiffness"};
  for (int k = 0; k < 3; ++k)
    for (Eigen::Index i = 0; i < m; ++i) {
      const double v = (*vs[k])[i];
      if (!std::isfinite(v)) fail(std::string(names[k]) + "[" + std::to_string(i) + "]: must be finite, got " + detail::num(v));
      if (!(v > 0.0))
        fail(std::string(names[k]) + "[" + std::to_string(i) + "]: must be > 0 (positive definite), got " + detail::num(v));
    }
  return Impedance(mass.asDiagonal().toDenseMatrix(), damping.asDiagonal().toDenseMatrix(),
                   stiffness.asDiagonal().toDenseMatrix());
}

Impedance::Impedance(const Eigen::MatrixXd& mass, const Eigen::MatrixXd& damping, const Eigen::MatrixXd& stiffness) {
  check_dim(mass);
  detail::check_spd("mass", mass);
  m_ = static_cast<int>(mass.rows());
  if (damping.rows() != m_ || damping.cols() != m_)
    fail("damping: wrong size, expected " + std::to_string(m_) + "x" + std::to_string(m_) + ", got " +
         std::to_string(damping.rows()) + "x" + std::to_string(damping.cols()));
  if (stiffness.rows() != m_ || stiffness.cols() != m_)
    fail("stiffness: wrong size, expected " + std::to_string(m_) + "x" + std::to_string(m_) + ", got " +
         std::to_string(stiffness.rows()) + "x" + std::to_string(stiffness.cols()));
  detail::check_spd("damping", damping);
  detail::check_spd("stiffness", stiffness);
  // symmetrize exactly (the check allowed 1e-9 relative asymmetry)
  M_ = 0.5 * (mass + mass.transpose());
  D_ = 0.5 * (damping + damping.transpose());
  K_ = 0.5 * (stiffness + stiffness.transpose());
  // K = M_v⁻¹ [D_v  K_v  I]   (eq. 11)
  Eigen::MatrixXd DKI(m_, 3 * m_);
  DKI << D_, K_, Eigen::MatrixXd::Identity(m_, m_);
  gain_ = M_.llt().solve(DKI);
  auto is_diag = [](const Eigen::MatrixXd& a) {
    return (a - Eigen::MatrixXd(a.diagonal().asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
  };
  diagonal_ = is_diag(M_) && is_diag(D_) && is_diag(K_);
}

}  // namespace mpic
