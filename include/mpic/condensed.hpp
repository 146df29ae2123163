// mpic: the old path of "mpic/mpc/condensed.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/mpc/condensed.hpp"
