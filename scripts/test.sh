#!/usr/bin/env bash
# Installs everything (scripts/setup.sh), then runs the C++ tests (GoogleTest via ctest) and the
# Python tests (pytest) tier by tier: the default tier, then the packaging and cluster tier; tests
# marked `slow` run with MPIC_TEST_ALL=1 only.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
echo "== C++ tests"
# The tests are added to the tree that `pip install .` just built (build/<wheel tag>, see
# pyproject.toml), so that the libraries, mpic::arm with Pinocchio above all, compile once.
B=$(ls -td build/cp*/ 2>/dev/null | head -1 || true)
if [ -n "$B" ] && [ -f "$B/CMakeCache.txt" ]; then
  cmake -S . -B "$B" -DMPIC_BUILD_TESTS=ON > build-cpp-tests.log 2>&1 || { cat build-cpp-tests.log; exit 1; }
  TARGETS="--target mpic_tests --target mpic_fri_tests"
  grep -q "^MPIC_WITH_ARM:BOOL=ON" "$B/CMakeCache.txt" && TARGETS="$TARGETS --target mpic_arm_tests"
  grep -q "^MPIC_SIM_BUILT:INTERNAL=ON" "$B/CMakeCache.txt" && TARGETS="$TARGETS --target mpic_sim_tests"
  cmake --build "$B" -j2 $TARGETS >> build-cpp-tests.log 2>&1 || { tail -50 build-cpp-tests.log; exit 1; }
  (cd "$B" && ctest --output-on-failure -j2)
  # leave the tree as pip configures it (a later `pip install .` would build the tests too)
  cmake -S . -B "$B" -DMPIC_BUILD_TESTS=OFF >> build-cpp-tests.log 2>&1
else                                   # no pip build tree: a tree of its own
  PREFIX=$(python -m cmeel cmake 2>/dev/null)
  B=build/cpp-tests
  cmake -S . -B "$B" -G Ninja -DMPIC_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$PREFIX" -DPython_EXECUTABLE="$(command -v python)" > build-cpp-tests.log 2>&1 \
    || { cat build-cpp-tests.log; exit 1; }
  cmake --build "$B" -j2 >> build-cpp-tests.log 2>&1 || { tail -50 build-cpp-tests.log; exit 1; }
  (cd "$B" && ctest --output-on-failure -j2)
fi
# Python tiers (markers in pyproject.toml): the default tier (unit + integration), then the
# packaging and cluster tier; `slow` only with MPIC_TEST_ALL=1.
if [ "${MPIC_TEST_ALL:-0}" = "1" ]; then
  echo "== Python tests: every tier (MPIC_TEST_ALL=1: default, packaging, cluster, slow)"
  python -m pytest -q -m "" tests/python
else
  echo "== Python tests: default tier (unit + integration; not slow, packaging, cluster)"
  python -m pytest -q --durations=15 tests/python
  echo "== Python tests: packaging and cluster tier (fresh venv, wheel, installed C++; Ray, Dask)"
  python -m pytest -q --durations=10 -m "(packaging or cluster) and not slow" tests/python
fi
