cmake_minimum_required(VERSION 3.18)
project(mpic VERSION 0.1.0 LANGUAGES CXX)

# ---------------------------------------------------------------------------
# mpic: Model Predictive Impedance Control (C++17 core + optional Python binding)
# The core depends on Eigen and the QP backends only.
# ---------------------------------------------------------------------------
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MPIC_BUILD_PYTHON "Build the nanobind extension mpic._core" ${SKBUILD})
option(MPIC_BUILD_TESTS "Build the C++ tests (GoogleTest)" OFF)
option(MPIC_BUILD_BENCHMARKS "Build the C++ benchmark driver" ${SKBUILD})
option(MPIC_WITH_QPOASES "Build the qpOASES backend" ON)
option(MPIC_WITH_ARM "Build the arm controller mpic::arm (needs Pinocchio)" ON)
option(MPIC_WITH_MUJOCO "Build the compiled simulation tick of mpic.sim (needs the mujoco package's headers)" ON)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

# Dependencies come from PyPI wheels (cmeel-eigen, cmeel-qpoases): `python -m cmeel cmake`
# prints the prefix. scikit-build-core passes it through CMAKE_PREFIX_PATH (see pyproject.toml).
find_package(Python 3.9 COMPONENTS Interpreter)
if(Python_Interpreter_FOUND)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                  OUTPUT_VARIABLE MPIC_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET
                  RESULT_VARIABLE _cmeel_rv)
  if(_cmeel_rv EQUAL 0 AND EXISTS "${MPIC_CMEEL_PREFIX}")
    list(APPEND CMAKE_PREFIX_PATH "${MPIC_CMEEL_PREFIX}")
    message(STATUS "mpic: cmeel prefix ${MPIC_CMEEL_PREFIX}")
  endif()
endif()
find_package(Eigen3 3.3 REQUIRED CONFIG)
if(MPIC_WITH_QPOASES)
  include(mpicQpOASES)   # defines the imported target mpic::qpOASES
endif()
if(MPIC_WITH_ARM)
  # Pinocchio C++ from the `pin` wheel (its config also wants cmeel-urdfdom-headers)
  find_package(pinocchio CONFIG REQUIRED)
  get_filename_component(MPIC_PINOCCHIO_LIBDIR "${pinocchio_DIR}/../.." ABSOLUTE)
endif()

# The compiled simulation tick (src/sim, mpic._core.sim): MuJoCo's headers from the `mujoco`
# wheel (a build requirement); its functions are resolved at run time from the library that
# the `mujoco` package loads, so nothing links a MuJoCo library (a core-only install works).
set(MPIC_SIM OFF)
if(MPIC_WITH_ARM AND MPIC_WITH_MUJOCO AND Python_Interpreter_FOUND)
  execute_process(COMMAND "${Python_EXECUTABLE}" -c "import mujoco, os; print(os.path.dirname(mujoco.__file__))"
                  OUTPUT_VARIABLE MPIC_MUJOCO_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(MPIC_MUJOCO_DIR AND EXISTS "${MPIC_MUJOCO_DIR}/include/mujoco/mujoco.h")
    set(MPIC_SIM ON)
    file(GLOB MPIC_MUJOCO_LIB "${MPIC_MUJOCO_DIR}/libmujoco.so*")
    message(STATUS "mpic: MuJoCo headers in ${MPIC_MUJOCO_DIR}/include (the simulation tick)")
  else()
    message(WARNING "mpic: no `mujoco` package with headers for ${Python_EXECUTABLE}: mpic.sim will not run "
                    "(pip install mujoco==4.0.1 before building, or -DMPIC_WITH_MUJOCO=OFF)")
  endif()
endif()
set(MPIC_SIM_BUILT ${MPIC_SIM} CACHE INTERNAL "the simulation tick is built (scripts/test.sh)")
set(MPIC_SIM_SOURCES src/sim/mujoco_api.cpp src/sim/coulomb_friction.cpp src/sim/sim_sensors.cpp src/sim/sim_loop.cpp)

set(MPIC_SOURCES
  src/mpc/impedance.cpp
  src/mpc/limits.cpp
  src/mpc/prediction.cpp
  src/mpc/condensed.cpp
  src/mpc/row_structure.cpp
  src/qp/dual_active_set.cpp
  src/control/hard_first.cpp
  src/control/qp_strategy.cpp
  src/control/impedance_controller.cpp
  src/control/fallback.cpp
  src/control/coupled_qp.cpp
  src/control/split_qp.cpp
  src/control/safe_cut.cpp
  src/qp/qp_solver.cpp
  src/control/controller.cpp
  src/control/controller_exchange.cpp
  src/control/energy_tank.cpp)
if(MPIC_WITH_QPOASES)
  list(APPEND MPIC_SOURCES src/qp/qpoases_backend.cpp)
endif()
# the condensed problem by concept, and one file per constraint family (src/mpc/rows/*.cpp)
file(GLOB MPIC_ROW_FAMILY_SOURCES RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS src/mpc/rows/*.cpp)
list(APPEND MPIC_SOURCES src/mpc/condensed_rows.cpp src/mpc/condensed_bounds.cpp src/mpc/condensed_rollout.cpp
     ${MPIC_ROW_FAMILY_SOURCES})

add_library(mpic STATIC ${MPIC_SOURCES})
add_library(mpic::mpic ALIAS mpic)
if(SKBUILD)
  set(MPIC_INSTALL_PREFIX "mpic/cpp")
else()
  set(MPIC_INSTALL_PREFIX ".")
endif()
target_include_directories(mpic PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${MPIC_INSTALL_PREFIX}/include>)
target_link_libraries(mpic PUBLIC Eigen3::Eigen)
target_include_directories(mpic PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")  # the internal headers of src/<area>/
if(MPIC_WITH_QPOASES)
  target_link_libraries(mpic PRIVATE mpic::qpOASES)
  target_compile_definitions(mpic PUBLIC MPIC_WITH_QPOASES=1)
endif()
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(mpic PRIVATE -Wall -Wextra -Wpedantic)
endif()

# ---------------------------------------------------------------------------
# The arm controller (mpic::arm): eqs. 1-4, task state and safety paths on top of the QP core,
# with Pinocchio. Its public headers need Eigen only (Pinocchio stays in src/arm/).
# ---------------------------------------------------------------------------
set(MPIC_ARM_SOURCES
  src/arm/torque_law.cpp
  src/arm/joint_limits.cpp
  src/arm/observer.cpp
  src/arm/collision.cpp
  src/arm/arm_model.cpp
  src/arm/arm_model_archive.cpp
  src/arm/arm_controller.cpp
  src/arm/arm_controller_setup.cpp
  src/arm/arm_controller_safety.cpp)
if(MPIC_WITH_ARM)
  add_library(mpic_arm STATIC ${MPIC_ARM_SOURCES})
  add_library(mpic::arm ALIAS mpic_arm)
  set_target_properties(mpic_arm PROPERTIES EXPORT_NAME arm)
  target_include_directories(mpic_arm PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${MPIC_INSTALL_PREFIX}/include>)
  target_link_libraries(mpic_arm PUBLIC mpic PRIVATE pinocchio::pinocchio)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(mpic_arm PRIVATE -Wall -Wextra)
  endif()
endif()

# ---------------------------------------------------------------------------
# Install: headers, static library and an exported mpic::mpic target.
# In a wheel everything goes below <site-packages>/mpic/ so that
# `python -c "import mpic; print(mpic.cmake_prefix())"` is a CMAKE_PREFIX_PATH.
# ---------------------------------------------------------------------------
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(MPIC_CMAKE_DIR "${MPIC_INSTALL_PREFIX}/lib/cmake/mpic")
set(MPIC_INSTALL_TARGETS mpic)
if(MPIC_WITH_ARM)
  list(APPEND MPIC_INSTALL_TARGETS mpic_arm)
endif()
install(TARGETS ${MPIC_INSTALL_TARGETS} EXPORT mpicTargets
  ARCHIVE DESTINATION ${MPIC_INSTALL_PREFIX}/lib
  LIBRARY DESTINATION ${MPIC_INSTALL_PREFIX}/lib
  INCLUDES DESTINATION ${MPIC_INSTALL_PREFIX}/include)
install(DIRECTORY include/mpic DESTINATION ${MPIC_INSTALL_PREFIX}/include)
install(EXPORT mpicTargets NAMESPACE mpic:: DESTINATION ${MPIC_CMAKE_DIR})
configure_package_config_file(cmake/mpicConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/mpicConfig.cmake"
  INSTALL_DESTINATION ${MPIC_CMAKE_DIR})
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/mpicConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/mpicConfig.cmake"
  "${CMAKE_CURRENT_BINARY_DIR}/mpicConfigVersion.cmake"
  cmake/mpicQpOASES.cmake
  DESTINATION ${MPIC_CMAKE_DIR})

# ---------------------------------------------------------------------------
if(MPIC_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
  find_package(nanobind CONFIG REQUIRED)
  set(MPIC_BINDING_SOURCES bindings/module.cpp bindings/energy_tank.cpp bindings/problem.cpp)
  if(MPIC_WITH_ARM)
    list(APPEND MPIC_BINDING_SOURCES bindings/arm.cpp bindings/arm_model.cpp bindings/arm_settings.cpp
      bindings/arm_output.cpp bindings/arm_convert.cpp)
  endif()
  if(MPIC_SIM)
    list(APPEND MPIC_BINDING_SOURCES bindings/sim.cpp ${MPIC_SIM_SOURCES})
  endif()
  nanobind_add_module(_core NB_STATIC ${MPIC_BINDING_SOURCES})
  if(MPIC_SIM)
    target_include_directories(_core PRIVATE "${MPIC_MUJOCO_DIR}/include")
    target_compile_definitions(_core PRIVATE MPIC_WITH_MUJOCO=1)
    target_link_libraries(_core PRIVATE ${CMAKE_DL_LIBS})
  endif()
  target_link_libraries(_core PRIVATE mpic)
  if(MPIC_WITH_ARM)
    target_link_libraries(_core PRIVATE mpic_arm)
    target_compile_definitions(_core PRIVATE MPIC_WITH_ARM=1)
  endif()
  # the qpOASES and Pinocchio shared libraries live in <site-packages>/cmeel.prefix/lib
  set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib;${qpOASES_LIBRARY_DIR};${MPIC_PINOCCHIO_LIBDIR}")
  install(TARGETS _core LIBRARY DESTINATION mpic)
endif()

if(MPIC_BUILD_BENCHMARKS)
  add_executable(mpic_bench benchmarks/bench_qp.cpp)
  target_link_libraries(mpic_bench PRIVATE mpic)
  if(MPIC_WITH_QPOASES)
    target_link_libraries(mpic_bench PRIVATE mpic::qpOASES)
    set_target_properties(mpic_bench PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib;${qpOASES_LIBRARY_DIR}")
  endif()
  # the stage-structured (Riccati interior-point) route of the real-time issue, measured
  # (benchmarks/stage_ipm.hpp; not installed)
  add_executable(mpic_stage_ipm_probe benchmarks/stage_ipm_probe.cpp)
  target_link_libraries(mpic_stage_ipm_probe PRIVATE mpic)
  add_executable(mpic_bench_online benchmarks/bench_online.cpp)
  target_link_libraries(mpic_bench_online PRIVATE mpic)
  if(MPIC_WITH_QPOASES)
    target_link_libraries(mpic_bench_online PRIVATE mpic::qpOASES)
    set_target_properties(mpic_bench_online PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib;${qpOASES_LIBRARY_DIR}")
  endif()
  if(SKBUILD)
    install(TARGETS mpic_bench mpic_bench_online RUNTIME DESTINATION mpic/bin)
  else()
    install(TARGETS mpic_bench mpic_bench_online RUNTIME DESTINATION bin)
  endif()
endif()

if(MPIC_BUILD_BENCHMARKS AND MPIC_WITH_ARM)
  add_executable(mpic_bench_arm benchmarks/bench_arm.cpp)
  target_link_libraries(mpic_bench_arm PRIVATE mpic_arm pinocchio::pinocchio)
  set_target_properties(mpic_bench_arm PROPERTIES INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib;${MPIC_PINOCCHIO_LIBDIR}")
  if(SKBUILD)
    install(TARGETS mpic_bench_arm RUNTIME DESTINATION mpic/bin)
  else()
    install(TARGETS mpic_bench_arm RUNTIME DESTINATION bin)
  endif()
endif()

if(MPIC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()

# ---------------------------------------------------------------------------
# KUKA FRI (src/fri): the wire codec and client session; no dependency beyond the C++ library.
# Bound as mpic._core.fri (bindings/fri.cpp).
# ---------------------------------------------------------------------------
# the codec, one step a file: wire primitives (wire.hpp), shared sub-messages, each message's
# encoder and decoder, the 2.7 frame, version detection
set(MPIC_FRI_SOURCES src/fri/encode_parts.cpp src/fri/decode_parts.cpp src/fri/encode_command.cpp
  src/fri/encode_monitoring.cpp src/fri/decode_command.cpp src/fri/decode_monitoring.cpp
  src/fri/frame.cpp src/fri/detect_version.cpp src/fri/codec_error.cpp
  src/fri/client.cpp src/fri/link.cpp)
add_library(mpic_fri STATIC ${MPIC_FRI_SOURCES})
target_include_directories(mpic_fri PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${MPIC_INSTALL_PREFIX}/include>)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(mpic_fri PRIVATE -Wall -Wextra -Wpedantic)
endif()
if(MPIC_BUILD_PYTHON)
  target_sources(_core PRIVATE bindings/fri.cpp bindings/fri_messages.cpp bindings/fri_codec.cpp
    bindings/fri_client.cpp bindings/fri_link.cpp bindings/fri_tick.cpp)
  target_link_libraries(_core PRIVATE mpic_fri)
  if(MPIC_WITH_ARM)  # the driver's per-tick path: link, client and arm controller in one call
    target_sources(_core PRIVATE src/fri/driver_tick.cpp)
  endif()
endif()
