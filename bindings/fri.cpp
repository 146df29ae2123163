// Python binding of the FRI wire codec and client session (src/fri): mpic._core.fri.
// Messages cross as dicts keyed by the protocol's field names (camelCase, absent = not present),
// for tests and tools; the per-tick path (FriClient.receive / answer) passes bytes and arrays.
// The parts: fri_messages.cpp (dicts), fri_codec.cpp (codec functions), fri_client.cpp,
// fri_link.cpp, fri_tick.cpp (the tick with the arm controller); fri_parts.hpp declares them.
#include "fri_parts.hpp"

namespace mpic_py {

void bind_fri(nb::module_& mod) {
  nb::module_ m = mod.def_submodule("fri", "KUKA FRI wire codec and client session (C++, no allocation per tick)");
  bind_fri_codec(m);
#ifdef MPIC_WITH_ARM
  bind_fri_arm_step(m);
#endif
  bind_fri_client(m);
  bind_fri_link(m);
}

}  // namespace mpic_py
