// The few MuJoCo functions the compiled simulation loop calls, resolved at run time from the
// libmujoco that the `mujoco` Python package has loaded (mpic links no MuJoCo library; the
// structs' layout comes from the headers of the same MuJoCo version, checked at load()).
#pragma once

#include <mujoco/mujoco.h>

#include <string>

namespace mpic::sim {

struct MujocoApi {
  void (*step)(const mjModel*, mjData*) = nullptr;     ///< mj_step
  void (*forward)(const mjModel*, mjData*) = nullptr;  ///< mj_forward
  int (*version)() = nullptr;                          ///< mj_version

  /// The functions of the library at `path` (libmujoco.so.*). Throws std::runtime_error naming
  /// the path when it cannot be opened, lacks a symbol, or is not the version of the headers
  /// mpic was compiled with (mjVERSION_HEADER). Setup only; the result is cached per process.
  static const MujocoApi& load(const std::string& path);
};

/// The MuJoCo version of the headers this build uses (mjVERSION_HEADER, e.g. 4000001).
int header_version();

}  // namespace mpic::sim
