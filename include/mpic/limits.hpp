// mpic: the old path of "mpic/mpc/limits.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/mpc/limits.hpp"
