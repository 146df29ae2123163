#!/usr/bin/env bash
# Installs everything (scripts/setup.sh), then runs the C++ tests (GoogleTest via ctest) and the
# Python tests (pytest). The default run skips tests marked `slow`; MPIC_TEST_ALL=1 runs all.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
PREFIX=$(python -m cmeel cmake 2>/dev/null)
echo "== C++ tests"
cmake -S . -B build/cpp-tests -G Ninja -DMPIC_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PREFIX" -DPython_EXECUTABLE="$(command -v python)" > build-cpp-tests.log 2>&1 \
  || { cat build-cpp-tests.log; exit 1; }
cmake --build build/cpp-tests -j2 >> build-cpp-tests.log 2>&1 || { tail -50 build-cpp-tests.log; exit 1; }
(cd build/cpp-tests && ctest --output-on-failure -j2)
echo "== Python tests"
if [ "${MPIC_TEST_ALL:-0}" = "1" ]; then
  python -m pytest -q -m "" tests/python
else
  python -m pytest -q tests/python
fi
