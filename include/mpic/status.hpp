// mpic: the old path of "mpic/control/status.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/control/status.hpp"
