#!/usr/bin/env bash
# Every test of the project, in the order a reader expects them and exiting non-zero if any
# fails: the Python suite (python -m pytest, one worker per core), the C++ tests (ctest; strict
# warnings as errors), the consumer project of examples/cpp against the installed CMake package,
# and the C++ tests again under AddressSanitizer + UndefinedBehaviorSanitizer.
#
#   bash tests/run_all.sh            (after pip install ".[test]"; arguments go to pytest)
#
# The two C++ builds start first, in the background at the lowest CPU priority (nice 19): they
# take only the cycles pytest leaves idle (its workers wait on the model builds at times) and do
# not slow it; their output goes to build/test-logs/ and is shown if they fail. The C++ tests
# themselves run after pytest, each build then up to date.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
logs="$root/build/test-logs"
mkdir -p "$logs"
start=$(date +%s)

# In a process group of its own (job control on for this one job), so that a failure here ends
# its compilers too; not in a session of its own (setsid): with the kernel's autogroup
# scheduling a new session is a new scheduling group, in which nice 19 no longer yields to
# pytest (seen: the background compilers took half the CPU).
set -m
nice -n 19 bash -c "bash '$root/tests/cpp/run.sh' --build-only && bash '$root/tests/cpp/run.sh' --sanitize --build-only" \
  > "$logs/cpp-builds.log" 2>&1 &
builds=$!
set +m
trap 'kill -- -"$builds" 2>/dev/null || true' EXIT

cd "$root"
python -m pytest "$@"
echo "run_all.sh: pytest done at $(($(date +%s) - start)) s"

if ! wait "$builds"; then
  cat "$logs/cpp-builds.log" >&2
  echo "run_all.sh: building the C++ tests failed (log above: $logs/cpp-builds.log)" >&2
  exit 1
fi
trap - EXIT
echo "run_all.sh: C++ test builds (in the background) done at $(($(date +%s) - start)) s"

bash tests/cpp/run.sh --example
bash tests/cpp/run.sh --sanitize
echo "run_all.sh: every test passed in $(($(date +%s) - start)) s"
