// mpic: Model Predictive Impedance Control — umbrella header.
#pragma once
#include "mpic/condensed.hpp"
#include "mpic/controller.hpp"
#include "mpic/dual_active_set.hpp"
#include "mpic/impedance.hpp"
#include "mpic/limits.hpp"
#include "mpic/prediction.hpp"
#include "mpic/qp_solver.hpp"
#include "mpic/status.hpp"
#include "mpic/version.hpp"
#include "mpic/energy_tank.hpp"
