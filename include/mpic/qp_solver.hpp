// mpic: the old path of "mpic/qp/qp_solver.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/qp/qp_solver.hpp"
