// mpic: forwarding header; the solver is in mpic/qp/dual_active_set.hpp.
#pragma once
#include "mpic/qp/dual_active_set.hpp"
