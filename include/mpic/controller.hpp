// mpic: the old path of "mpic/control/controller.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/control/controller.hpp"
