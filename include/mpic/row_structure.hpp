// mpic: the old path of "mpic/detail/row_structure.hpp", kept for compatibility (include the new path).
#pragma once
#include "mpic/detail/row_structure.hpp"
