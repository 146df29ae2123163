# The iiwa 14 under the arm controller (mpic::arm) in a closed loop with MuJoCo's C API, built
# against the installed package. MuJoCo's library and headers come from the `mujoco` wheel:
#   cmake -S examples/cpp_arm -B build/cpp_arm \
#     -DCMAKE_PREFIX_PATH="$(python -c 'import mpic; print(mpic.cmake_prefix())');$(python -m cmeel cmake)" \
#     -DMUJOCO_DIR="$(python -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))')"
#   cmake --build build/cpp_arm && build/cpp_arm/mpic_arm_mujoco "$(python -c 'import mpic.assets as m; print(m.IIWA14_XML)')"
cmake_minimum_required(VERSION 3.18)
project(mpic_arm_mujoco CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(mpic REQUIRED CONFIG)
set(MUJOCO_DIR "" CACHE PATH "the mujoco wheel's package directory (holds include/ and libmujoco.so.*)")
file(GLOB _mujoco_lib "${MUJOCO_DIR}/libmujoco.so*")
if(NOT _mujoco_lib OR NOT EXISTS "${MUJOCO_DIR}/include/mujoco/mujoco.h")
  message(FATAL_ERROR "MUJOCO_DIR='${MUJOCO_DIR}': no libmujoco.so* and include/mujoco/mujoco.h there "
                      "(python -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))')")
endif()
list(GET _mujoco_lib 0 _mujoco_lib)
add_library(mujoco::mujoco SHARED IMPORTED)
set_target_properties(mujoco::mujoco PROPERTIES IMPORTED_LOCATION "${_mujoco_lib}"
                      INTERFACE_INCLUDE_DIRECTORIES "${MUJOCO_DIR}/include")
add_executable(mpic_arm_mujoco main.cpp)
target_link_libraries(mpic_arm_mujoco PRIVATE mpic::arm mujoco::mujoco)
