# A minimal consumer of the installed mpic package:
#   cmake -S examples/cpp -B build/example -DCMAKE_PREFIX_PATH="$(python -c 'import mpic; print(mpic.cmake_prefix())');$(python -m cmeel cmake)"
cmake_minimum_required(VERSION 3.18)
project(mpic_example CXX)
find_package(mpic REQUIRED CONFIG)
add_executable(mpic_example main.cpp)
target_link_libraries(mpic_example PRIVATE mpic::mpic)
