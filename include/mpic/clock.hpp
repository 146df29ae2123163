// mpic: the old path of "mpic/qp/clock.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/qp/clock.hpp"
