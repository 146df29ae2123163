// mpic: the old path of "mpic/control/energy_tank.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/control/energy_tank.hpp"
