#!/usr/bin/env bash
# Builds bstune and runs the whole test suite:
#   1. Release build (library, CLI, tests, benchmarks) and every ctest test;
#   2. an AddressSanitizer + UndefinedBehaviorSanitizer build with clang of the unit tests and
#      the libFuzzer targets (ctest labels fast and fuzz; CMake target sanitizer_tests), run
#      under it: the fuzz targets' smoke run is a fixed number of executions from the seed
#      corpus (scripts/fuzz.sh is the long campaign); the statistical and shipped-job tests run
#      in 1 only (tests/CMakeLists.txt says why); this build has no MPI, the Release build has
#      it (its MPI tests run mpirun).
# Options: --no-sanitize (skip 2), --sanitize-only (skip 1). Env: JOBS (default: nproc),
# TEST_TIMEOUT (seconds per test, default 600).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs="${JOBS:-$(nproc)}"
# A test that hangs fails after this many seconds (unless it states a TIMEOUT of its own)
# instead of holding the run: the longest test takes about a minute on a 2-core machine.
timeout="${TEST_TIMEOUT:-600}"
release=1
sanitize=1
for arg in "$@"; do
  case "$arg" in
    --no-sanitize) sanitize=0 ;;
    --sanitize-only) release=0 ;;
    *) echo "usage: $0 [--no-sanitize|--sanitize-only]" >&2; exit 2 ;;
  esac
done
# Ninja when available, unless a build directory already chose its generator (the README's main
# command configures build/ with CMake's default).
generator_for() {
  if [[ ! -f "$1/CMakeCache.txt" ]] && command -v ninja >/dev/null; then echo "-GNinja"; fi
}
if ((release)); then
  cmake -S . -B build $(generator_for build) -DCMAKE_BUILD_TYPE=Release
  cmake --build build -j "$jobs"
  ctest --test-dir build --output-on-failure -j "$jobs" --timeout "$timeout"
fi
if ((sanitize)); then
  # -O2 and line tables only (-g1): the sanitizers' reports keep file:line; full debug
  # information (-g) would double the build, and -O2 runs the tests in half the time of -O1 for
  # the same build time. Only the tests the sanitizer run executes are built.
  # Without MPI: the Release build has it, so both ways build and pass.
  CXX=clang++ cmake -S . -B build-sanitize $(generator_for build-sanitize) \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g1 -DNDEBUG" \
    -DBSTUNE_SANITIZE=ON -DBSTUNE_FUZZ=ON -DBSTUNE_BUILD_BENCHMARKS=OFF -DBSTUNE_MPI=OFF
  cmake --build build-sanitize -j "$jobs" --target sanitizer_tests
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build-sanitize --output-on-failure -j "$jobs" -L 'fast|fuzz' --timeout "$timeout"
fi
