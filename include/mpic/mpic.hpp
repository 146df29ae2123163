// mpic: Model Predictive Impedance Control — umbrella header.
#pragma once
#include "mpic/control/controller.hpp"
#include "mpic/control/energy_tank.hpp"
#include "mpic/control/status.hpp"
#include "mpic/qp/dual_active_set.hpp"
#include "mpic/mpc/condensed.hpp"
#include "mpic/mpc/impedance.hpp"
#include "mpic/mpc/limits.hpp"
#include "mpic/mpc/prediction.hpp"
#include "mpic/qp/qp_solver.hpp"
#include "mpic/version.hpp"
