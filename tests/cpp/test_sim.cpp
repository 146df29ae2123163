// The compiled simulation tick (src/sim): no allocation per tick on a closed loop with MuJoCo (the
// iiwa 14 of the package and a block sliding under the explicit friction), finite torques, and the
// friction against its law. MuJoCo's functions come from the `mujoco` wheel's library at run time,
// as in the package.
#include <gtest/gtest.h>

#include "sim/sim_loop.hpp"

#include <dlfcn.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "alloc_tracker.hpp"
#include "common.hpp"

namespace {

struct Mj {
  mjModel* (*loadXML)(const char*, const mjVFS*, char*, int) = nullptr;
  mjData* (*makeData)(const mjModel*) = nullptr;
  void (*deleteData)(mjData*) = nullptr;
  void (*deleteModel)(mjModel*) = nullptr;
  int (*name2id)(const mjModel*, int, const char*) = nullptr;
};

Mj load_extra() {
  void* h = dlopen(MPIC_TEST_MUJOCO_LIB, RTLD_NOW | RTLD_LOCAL);
  EXPECT_NE(h, nullptr);
  Mj m;
  m.loadXML = reinterpret_cast<decltype(m.loadXML)>(dlsym(h, "mj_loadXML"));
  m.makeData = reinterpret_cast<decltype(m.makeData)>(dlsym(h, "mj_makeData"));
  m.deleteData = reinterpret_cast<decltype(m.deleteData)>(dlsym(h, "mj_deleteData"));
  m.deleteModel = reinterpret_cast<decltype(m.deleteModel)>(dlsym(h, "mj_deleteModel"));
  m.name2id = reinterpret_cast<decltype(m.name2id)>(dlsym(h, "mj_name2id"));
  return m;
}

/// The package's iiwa 14 and a 2 kg block on a frictionless (condim 1) floor with μ = 0.3.
std::string scene_file() {
  const std::string path = testing::TempDir() + "mpic_sim_test_scene.xml";
  std::ofstream f(path);
  f << "<mujoco><include file=\"" << MPIC_TEST_IIWA_XML << "\"/>"
    << "<worldbody><geom name=\"floor\" type=\"plane\" size=\"5 5 0.1\" pos=\"0 0 -0.5\" contype=\"0\" "
       "conaffinity=\"1\" condim=\"1\" friction=\"0.3 0 0\"/>"
    << "<body name=\"block\" pos=\"1 1 -0.495\"><freejoint/><geom type=\"box\" size=\"0.05 0.05 0.005\" "
       "mass=\"2\" contype=\"1\" conaffinity=\"0\" condim=\"1\" friction=\"0 0 0\"/></body></worldbody></mujoco>";
  return path;
}

TEST(SimTick, NoAllocationFiniteTorquesAndFriction) {
  const auto& api = mpic::sim::MujocoApi::load(MPIC_TEST_MUJOCO_LIB);
  Mj mj = load_extra();
  char err[1000] = "";
  mjModel* m = mj.loadXML(scene_file().c_str(), nullptr, err, sizeof(err));
  ASSERT_NE(m, nullptr) << err;
  mjData* d = mj.makeData(m);
  const double q0[7] = {0.0, 0.785, 0.0, -1.571, 0.0, 0.785, 0.0};
  for (int i = 0; i < 7; ++i) d->qpos[i] = q0[i];
  api.forward(m, d);

  const double dt = 0.002;
  mpic::ArmSettings as;
  as.dt = dt;
  as.max_time_gap = std::numeric_limits<double>::infinity();
  mpic::ArmController arm(mpic::ArmModel(MPIC_TEST_IIWA_XML, "tip"), mpic_test::paper_impedance(), as);
  arm.set_ft_sensor("ft_site", 0.3, Eigen::Vector3d(0, 0, 0.05));
  mpic::ArmInput in = arm.make_input();
  mpic::ArmOutput out = arm.make_output();

  mpic::sim::SensorSettings ss;
  ss.qpos_address = {0, 1, 2, 3, 4, 5, 6};
  ss.sensordata_address = m->sensor_adr[mj.name2id(m, mjOBJ_SENSOR, "ft_force")];
  ss.dt = dt;
  ss.velocity_alpha = 1.0 - std::exp(-2.0 * M_PI * 50.0 * dt);
  ss.force_alpha = 0.3;
  ss.noise_capacity = 64;
  mpic::sim::SimSensors sensors(ss, &arm, &api);
  Eigen::VectorXd q(7);
  for (int i = 0; i < 7; ++i) q[i] = q0[i];
  sensors.reset(q, 0.0);
  mpic::sim::CoulombFriction friction(m, 1e-3);

  mpic::sim::LoopSettings ls;
  ls.dt = dt;
  ls.nsub = static_cast<int>(std::lround(dt / m->opt.timestep));
  ls.accel_alpha = ss.velocity_alpha;
  ls.columns = 40 + 3 * 7 + 2;
  ls.col_q = 40;
  ls.col_dq = 47;
  ls.col_tau = 54;
  ls.col_flags = 61;
  ls.col_ctrl_flags = 62;
  mpic::sim::SimLoop loop(ls, &arm, &in, &out, &sensors, &friction, &api, m, d);

  const int steps = 400, block = 50;
  std::vector<double> P(block * 6), V(block * 6, 0.0), A(block * 6, 0.0), rows(block * ls.columns);
  std::vector<std::int64_t> flags(block), ctrl(block);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::vector<double> nrow(6 * block);
  int finite = 0;
  long allocs = -1;
  for (int k0 = 0; k0 < steps; k0 += block) {
    for (int i = 0; i < block; ++i)
      for (int j = 0; j < 6; ++j) P[6 * i + j] = j == 0 ? 0.02 * std::sin(0.01 * (k0 + i)) : 0.0;
    for (double& x : nrow) x = noise(rng);
    ASSERT_TRUE(sensors.push_noise(nrow.data(), block));
    d->xfrc_applied[6 * (m->nbody - 1)] = 10.0;  // push the block: it slides, friction μ m g against it
    if (k0 == 100) {
      Tracker t;
      loop.run(k0, block, P.data(), V.data(), A.data(), rows.data(), flags.data(), ctrl.data());
      allocs = t.count();
    } else {
      loop.run(k0, block, P.data(), V.data(), A.data(), rows.data(), flags.data(), ctrl.data());
    }
    for (int i = 0; i < block; ++i) {
      bool ok = true;
      for (int c = 0; c < ls.columns; ++c) ok = ok && std::isfinite(rows[i * ls.columns + c]);
      finite += ok;
    }
  }
  EXPECT_EQ(allocs, 0) << "heap allocations in 50 ticks";
  EXPECT_EQ(finite, steps);
  for (int i = 0; i < 7; ++i) EXPECT_LE(std::abs(out.tau[i]), arm.torque_limits()[i]);
  // the block slides: the friction is μ m g = 0.3 · 2 · 9.81 against its velocity (−x)
  const auto& f = friction.last_force();
  EXPECT_NEAR(f[0], -0.3 * 2.0 * 9.81, 0.05 * 0.3 * 2.0 * 9.81);
  EXPECT_NEAR(f[1], 0.0, 1e-3);
  mj.deleteData(d);
  mj.deleteModel(m);
}

TEST(SimTick, WrongVersionOrPathIsAClearError) {
  EXPECT_THROW(mpic::sim::MujocoApi::load("/nonexistent/libmujoco.so"), std::runtime_error);
}

}  // namespace
