#include "mpic/mpc/impedance.hpp"

#include "validate.hpp"

#include <algorithm>
#include <cmath>

namespace mpic {

using detail::fail;

namespace {
// m ≤ 6: fixed-capacity matrices on the stack (no heap), for the in-place assign()
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
using SmallWide = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 18>;

// finite, symmetric (relative 1e-9), positive definite (Cholesky succeeds), without allocation
bool spd_ok(const Eigen::Ref<const Eigen::MatrixXd>& a, int m) noexcept {
  if (a.rows() != m || a.cols() != m) return false;
  double scale = 1.0;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < m; ++i) {
      if (!std::isfinite(a(i, j))) return false;
      scale = std::max(scale, std::abs(a(i, j)));
    }
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j)
      if (std::abs(a(i, j) - a(j, i)) > 1e-9 * scale) return false;
  Small s = 0.5 * (a + a.transpose());
  Eigen::LLT<Small> llt(s);
  return llt.info() == Eigen::Success;
}

bool is_diag(const Eigen::MatrixXd& a) {
  for (Eigen::Index j = 0; j < a.cols(); ++j)
    for (Eigen::Index i = 0; i < a.rows(); ++i)
      if (i != j && a(i, j) != 0.0) return false;
  return true;
}
}  // namespace

bool Impedance::assign(const Eigen::Ref<const Eigen::MatrixXd>& mass, const Eigen::Ref<const Eigen::MatrixXd>& damping,
                       const Eigen::Ref<const Eigen::MatrixXd>& stiffness) noexcept {
  if (!spd_ok(mass, m_) || !spd_ok(damping, m_) || !spd_ok(stiffness, m_)) return false;
  // via stack copies: the arguments may alias M_, D_, K_
  const Small M = 0.5 * (mass + mass.transpose()), D = 0.5 * (damping + damping.transpose()),
              K = 0.5 * (stiffness + stiffness.transpose());
  M_ = M;
  D_ = D;
  K_ = K;
  // K = M_v⁻¹ [D_v  K_v  I]   (eq. 11)
  SmallWide DKI(m_, 3 * m_);
  DKI.leftCols(m_) = D;
  DKI.middleCols(m_, m_) = K;
  DKI.rightCols(m_).setIdentity();
  Eigen::LLT<Small> llt(M);
  llt.solveInPlace(DKI);
  gain_ = DKI;
  diagonal_ = is_diag(M_) && is_diag(D_) && is_diag(K_);
  return true;
}

std::string Impedance::check(const Eigen::MatrixXd& mass, const Eigen::MatrixXd& damping,
                             const Eigen::MatrixXd& stiffness, int m) {
  try {
    Impedance probe(mass, damping, stiffness);
    if (probe.dim() != m)
      return "impedance: dimension " + std::to_string(probe.dim()) + ", the controller has m = " + std::to_string(m);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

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
  diagonal_ = is_diag(M_) && is_diag(D_) && is_diag(K_);
}

}  // namespace mpic
