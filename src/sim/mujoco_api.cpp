#include "mujoco_api.hpp"

#include <dlfcn.h>

#include <mutex>
#include <stdexcept>

namespace mpic::sim {

int header_version() { return mjVERSION_HEADER; }

const MujocoApi& MujocoApi::load(const std::string& path) {
  static std::mutex mu;
  static MujocoApi api;
  static std::string loaded;
  std::lock_guard<std::mutex> lock(mu);
  if (api.step != nullptr) {
    if (path != loaded)
      throw std::runtime_error("MuJoCo library '" + path + "': this process already uses '" + loaded + "'");
    return api;
  }
  // the `mujoco` package has loaded this file already: dlopen returns that handle
  void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (h == nullptr) {
    const char* e = dlerror();
    throw std::runtime_error("MuJoCo library '" + path + "': cannot be opened (" + (e ? e : "?") + ")");
  }
  MujocoApi a;
  a.step = reinterpret_cast<void (*)(const mjModel*, mjData*)>(dlsym(h, "mj_step"));
  a.forward = reinterpret_cast<void (*)(const mjModel*, mjData*)>(dlsym(h, "mj_forward"));
  a.version = reinterpret_cast<int (*)()>(dlsym(h, "mj_version"));
  if (!a.step || !a.forward || !a.version)
    throw std::runtime_error("MuJoCo library '" + path + "': mj_step, mj_forward or mj_version missing");
  if (a.version() != mjVERSION_HEADER)
    throw std::runtime_error("MuJoCo library '" + path + "' is version " + std::to_string(a.version()) +
                             ", mpic was built with the headers of " + std::to_string(mjVERSION_HEADER) +
                             ": reinstall mpic against this mujoco (pip install --force-reinstall mpic)");
  api = a;
  loaded = path;
  return api;
}

}  // namespace mpic::sim
