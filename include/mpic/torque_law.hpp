// mpic: the old path of "mpic/arm/torque_law.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/arm/torque_law.hpp"
