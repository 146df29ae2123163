// mpic: the old path of "mpic/mpc/prediction.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/mpc/prediction.hpp"
