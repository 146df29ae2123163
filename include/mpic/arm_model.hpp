// mpic: the old path of "mpic/arm/arm_model.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/arm/arm_model.hpp"
