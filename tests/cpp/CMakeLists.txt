find_package(GTest REQUIRED)

# The core is compiled again into the test with EIGEN_RUNTIME_NO_MALLOC so that Eigen itself
# asserts on any heap allocation while allocation is switched off (see test_no_alloc.cpp).
set(_core_sources)
foreach(src ${MPIC_SOURCES})
  list(APPEND _core_sources "${PROJECT_SOURCE_DIR}/${src}")
endforeach()

add_executable(mpic_tests test_no_alloc.cpp test_validation.cpp test_dual_active_set.cpp test_condensed.cpp test_hard_first.cpp test_capabilities.cpp test_online.cpp test_feedthrough.cpp test_stage_ipm.cpp ${_core_sources})
# the QP strategies' direct tests: SplitQp against the full QP, the clamped IC fallback's promises
target_sources(mpic_tests PRIVATE test_split_qp.cpp test_fallback.cpp)
target_include_directories(mpic_tests PRIVATE "${PROJECT_SOURCE_DIR}/include" "${PROJECT_SOURCE_DIR}/src")
target_compile_definitions(mpic_tests PRIVATE EIGEN_RUNTIME_NO_MALLOC)
# eigen_assert (used by EIGEN_RUNTIME_NO_MALLOC) must stay active in every build type
target_compile_options(mpic_tests PRIVATE -UNDEBUG)
find_package(Threads REQUIRED)
target_link_libraries(mpic_tests PRIVATE Eigen3::Eigen GTest::gtest GTest::gtest_main Threads::Threads)
if(MPIC_WITH_QPOASES)
  target_link_libraries(mpic_tests PRIVATE mpic::qpOASES)
  target_compile_definitions(mpic_tests PRIVATE MPIC_WITH_QPOASES=1)
  set_target_properties(mpic_tests PROPERTIES BUILD_RPATH "${qpOASES_LIBRARY_DIR}")
endif()
include(GoogleTest)
gtest_discover_tests(mpic_tests)

# The arm controller (mpic::arm, with Pinocchio): its own executable, linked against the library.
if(MPIC_WITH_ARM)
  # with the iiwa driver's per-tick path (src/fri/driver_tick.cpp, compiled into the module)
  add_executable(mpic_arm_tests test_arm.cpp test_torque_law.cpp test_fri_tick.cpp "${PROJECT_SOURCE_DIR}/src/fri/driver_tick.cpp")
  target_include_directories(mpic_arm_tests PRIVATE "${PROJECT_SOURCE_DIR}/include")
  target_compile_definitions(mpic_arm_tests PRIVATE
    MPIC_TEST_IIWA_XML="${PROJECT_SOURCE_DIR}/python/mpic/assets/iiwa14.xml"
    # the shared reference robot models, beside the checkout (as tests/python/conftest.py finds
    # them; MPIC_SHARED_DIR overrides it at run time)
    MPIC_TEST_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  target_compile_options(mpic_arm_tests PRIVATE -UNDEBUG)
  target_link_libraries(mpic_arm_tests PRIVATE mpic_arm mpic_fri pinocchio::pinocchio GTest::gtest GTest::gtest_main)
  set_target_properties(mpic_arm_tests PROPERTIES BUILD_RPATH "${MPIC_PINOCCHIO_LIBDIR};${qpOASES_LIBRARY_DIR}")
  gtest_discover_tests(mpic_arm_tests)
endif()

# The simulation tick (src/sim) on a MuJoCo closed loop: the mujoco wheel's headers, its library
# at run time (as in the package).
if(MPIC_WITH_ARM AND MPIC_SIM)
  list(GET MPIC_MUJOCO_LIB 0 _mujoco_lib)
  set(_sim_sources)
  foreach(src ${MPIC_SIM_SOURCES})
    list(APPEND _sim_sources "${PROJECT_SOURCE_DIR}/${src}")
  endforeach()
  add_executable(mpic_sim_tests test_sim.cpp ${_sim_sources})
  target_include_directories(mpic_sim_tests PRIVATE "${PROJECT_SOURCE_DIR}/include" "${PROJECT_SOURCE_DIR}/src"
                             "${MPIC_MUJOCO_DIR}/include")
  target_compile_definitions(mpic_sim_tests PRIVATE
    MPIC_TEST_IIWA_XML="${PROJECT_SOURCE_DIR}/python/mpic/assets/iiwa14.xml" MPIC_TEST_MUJOCO_LIB="${_mujoco_lib}")
  target_compile_options(mpic_sim_tests PRIVATE -UNDEBUG)
  target_link_libraries(mpic_sim_tests PRIVATE mpic_arm pinocchio::pinocchio GTest::gtest GTest::gtest_main ${CMAKE_DL_LIBS})
  set_target_properties(mpic_sim_tests PROPERTIES BUILD_RPATH "${MPIC_PINOCCHIO_LIBDIR};${qpOASES_LIBRARY_DIR}")
  gtest_discover_tests(mpic_sim_tests)
endif()

# The FRI codec and client session (src/fri): no dependency but the library itself.
add_executable(mpic_fri_tests test_fri.cpp)
target_link_libraries(mpic_fri_tests PRIVATE mpic_fri Eigen3::Eigen GTest::gtest GTest::gtest_main)
target_compile_options(mpic_fri_tests PRIVATE -UNDEBUG)
gtest_discover_tests(mpic_fri_tests)
