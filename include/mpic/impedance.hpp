// mpic: the old path of "mpic/mpc/impedance.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/mpc/impedance.hpp"
