#include "mpic/qp/qp_solver.hpp"

#include <chrono>

#include "mpic/qp/clock.hpp"

#include "mpic/qp/dual_active_set.hpp"
#include "mpic/control/status.hpp"
#include "validate.hpp"
#ifdef MPIC_WITH_QPOASES
#include "qpoases_backend.hpp"
#endif

namespace mpic {

std::unique_ptr<QpSolver> make_qp_solver(QpBackend backend) {
  switch (backend) {
    case QpBackend::kDualActiveSet:
      return std::make_unique<DualActiveSetSolver>();
    case QpBackend::kQpOases:
#ifdef MPIC_WITH_QPOASES
      return std::make_unique<QpOasesSolver>();
#else
      detail::fail("backend: qpOASES support was not compiled in");
#endif
  }
  detail::fail("backend: unknown value " + std::to_string(static_cast<int>(backend)));
}

double SteadyClock::now() noexcept {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

SteadyClock& SteadyClock::instance() noexcept {
  static SteadyClock c;
  return c;
}

const char* to_string(QpBackend b) noexcept {
  switch (b) {
    case QpBackend::kDualActiveSet: return "dual_active_set";
    case QpBackend::kQpOases: return "qpoases";
  }
  return "unknown";
}

const char* to_string(Status s) noexcept {
  switch (s) {
    case Status::kOptimal: return "optimal";
    case Status::kSoftConstraintsRelaxed: return "soft_constraints_relaxed";
    case Status::kInfeasible: return "infeasible";
    case Status::kIterationLimit: return "iteration_limit";
    case Status::kInvalidInput: return "invalid_input";
    case Status::kSolverError: return "solver_error";
    case Status::kStaleInput: return "stale_input";
    case Status::kTimeLimit: return "time_limit";
  }
  return "unknown";
}

}  // namespace mpic
