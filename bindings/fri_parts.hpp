// The pieces of the FRI binding (mpic._core.fri): the message conversions, the Python-side
// client and link objects and the function that binds each part. Private to bindings/.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <mpic/fri/client.hpp>
#include <mpic/fri/codec.hpp>
#include <mpic/fri/link.hpp>
#ifdef MPIC_WITH_ARM
#include <mpic/fri/driver_tick.hpp>
#endif

#include <arpa/inet.h>
#include <alloca.h>
#include <malloc.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <cerrno>
#include <memory>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iterator>
#include <string>

#include "common.hpp"
#ifdef MPIC_WITH_ARM
#include "py_arm.hpp"
#endif

namespace mpic_py {

namespace fri = mpic::fri;
using Bytes = nb::bytes;

// ---- bindings/fri_messages.cpp
fri::Version parse_version(const std::string& s);
const char* version_name(fri::Version v);
nb::dict monitoring_dict(const fri::MonitoringMessage& m, fri::Version v);
nb::dict command_dict(const fri::CommandMessage& m, fri::Version v);
fri::MonitoringMessage monitoring_from(const nb::dict& d);
fri::CommandMessage command_from(const nb::dict& d);

struct View {
  const std::uint8_t* p;
  std::size_t n;
};
View view(nb::handle h);

using Vec7 = nb::ndarray<nb::numpy, const double, nb::shape<7>>;
using In7 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
inline nb::object arr7(const double* v, nb::handle owner) {
  size_t shape[1] = {7};
  return nb::cast(Vec7(v, 1, shape, owner));
}

struct PyClient {
  fri::Client c;
  std::uint8_t buf[fri::kMaxDatagram];
  double tau_sent[7] = {0, 0, 0, 0, 0, 0, 0};  // the last torques active_step sent (rate limit)
  PyClient(fri::VersionMode m, fri::PositionCommand p) : c(m, p) {}
};

using Rows = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// The UDP link and (with the arm controller) the C++ tick. Python keeps the client and the arm
// controller alive through the references held here.
struct PyLink {
  fri::Link link;
  nb::object client_obj;
  PyClient* client;
  double rec[64] = {0};
#ifdef MPIC_WITH_ARM
  static_assert(fri::rec::kSize == 64, "record size");
  std::unique_ptr<fri::DriverTick> tick;
  nb::object arm_obj, P, V, A;
  fri::TickStatus status;
  // per-tick profile of stepped ticks (a benchmark's; off by default): rows of kProfileCols
  static constexpr int kProfileCols = 10;
  std::unique_ptr<double[]> prof;
  long prof_cap = 0, prof_n = 0;
#endif
  PyLink(nb::object c) : client_obj(std::move(c)), client(nb::cast<PyClient*>(client_obj)) {
#ifdef MPIC_WITH_ARM
    tick.reset(new fri::DriverTick(link, client->c));
#endif
  }
};

void bind_fri_codec(nb::module_& m);     // constants, memory locking, codec functions (fri_codec.cpp)
void bind_fri_client(nb::module_& m);    // FriClient (fri_client.cpp)
void bind_fri_link(nb::module_& m);      // FriLink and RECORD (fri_link.cpp)
#ifdef MPIC_WITH_ARM
void bind_fri_arm_step(nb::module_& m);  // the Python-path tick: wrench_from_joint_torque, active_step (fri_tick.cpp)
void bind_fri_link_tick(nb::class_<PyLink>& link);  // FriLink's C++ tick (fri_tick.cpp)
#endif

}  // namespace mpic_py
