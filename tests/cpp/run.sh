#!/usr/bin/env bash
# Configure, build and run the C++ tests (ctest) in build/cpp-tests.
#
#   tests/cpp/run.sh               -O1 build (PI_ROBUST_TEST_OPTIMIZATION), all tests
#   tests/cpp/run.sh --sanitize    the same under ASan + UBSan, in build/cpp-tests-sanitize (without the
#                                  three tests: tests/cpp/CMakeLists.txt says which and why)
#   tests/cpp/run.sh --unsanitizable   only those three, at -O1 (the README's test command: with
#                                  --sanitize, every test once)
#   tests/cpp/run.sh --example     then also install the CMake package to a temporary prefix and
#                                  build/run examples/cpp against it (examples/cpp/build_and_run.sh)
#   tests/cpp/run.sh --install-eigen   if there is no Eigen at all, pip-install cmeel-eigen into
#                                  the active Python environment first (e.g. a fresh CI venv)
#
# Eigen: a system Eigen >= 3.4 if CMake finds one; otherwise the cmeel-eigen wheel of the active
# Python ($PYTHON, else python3, else python), i.e. every <sys.path entry>/cmeel.prefix.
# Options combine. Exits non-zero if configuring, building or any test fails.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
sanitize=0
unsanitizable=0
example=0
install_eigen=()
for arg in "$@"; do
  case "$arg" in
    --sanitize) sanitize=1 ;;
    --unsanitizable) unsanitizable=1 ;;
    --example) example=1 ;;
    --install-eigen) install_eigen=(--install-eigen) ;;
    -h | --help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "run.sh: unknown argument '$arg' (valid: --sanitize, --unsanitizable, --example, --install-eigen, --help)" >&2; exit 2 ;;
  esac
done

if [ "$sanitize" = 1 ] && [ "$unsanitizable" = 1 ]; then
  echo "run.sh: --sanitize and --unsanitizable exclude each other (the first builds every test but the three the second builds)" >&2
  exit 2
fi

# shellcheck source=../../cmake/eigen_prefix.sh
. "$root/cmake/eigen_prefix.sh"
prefix_path=$(pi_robust_eigen_prefix_path ${install_eigen[@]+"${install_eigen[@]}"})

build="$root/build/cpp-tests"
flags=("-DPI_ROBUST_TEST_UNSANITIZABLE_ONLY=$([ "$unsanitizable" = 1 ] && echo ON || echo OFF)")
if [ "$sanitize" = 1 ]; then
  build="$root/build/cpp-tests-sanitize"
  # -g1 (line tables) is enough for the sanitizers' stack traces. -O0: with -O1, g++ 12 spent
  # over 20 minutes on test_simulation.cpp alone under the sanitizers (the flattened closed loops
  # instantiated for every sink); at -O0 it compiles in 34 s and runs in 37 s.
  san="-fsanitize=address,undefined -fno-omit-frame-pointer -g1"
  flags+=("-DCMAKE_CXX_FLAGS=$san" "-DCMAKE_EXE_LINKER_FLAGS=$san" "-DPI_ROBUST_TEST_OPTIMIZATION=-O0"
         "-DPI_ROBUST_TEST_SANITIZED=ON")
  export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
  export ASAN_OPTIONS="detect_leaks=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
fi
jobs=$(nproc 2>/dev/null || echo 2)

start=$(date +%s)
if ! cmake -S "$root" -B "$build" \
  -DPI_ROBUST_BUILD_TESTS=ON -DPI_ROBUST_BUILD_PYTHON=OFF \
  ${prefix_path:+"-DCMAKE_PREFIX_PATH=$prefix_path"} \
  ${flags[@]+"${flags[@]}"}; then
  echo "run.sh: configuring failed; if it is Eigen that is missing: apt-get install libeigen3-dev," >&2
  echo "        pip install cmeel-eigen into the active Python environment, or rerun with --install-eigen" >&2
  exit 1
fi
cmake --build "$build" --parallel "$jobs"
(cd "$build" && ctest --output-on-failure --parallel "$jobs" --timeout 120)
echo "run.sh: C++ tests passed in $(($(date +%s) - start)) s ($build)"

if [ "$example" = 1 ]; then
  "$root/examples/cpp/build_and_run.sh" ${install_eigen[@]+"${install_eigen[@]}"}
fi
