#!/usr/bin/env bash
# Install pi_robust's CMake package into a temporary prefix (a C++-only configure of the
# project: -DPI_ROBUST_BUILD_PYTHON=OFF, then cmake --install), configure this example against
# it with find_package(pi_robust), build it and run it. Everything happens in a fresh temporary
# directory, removed afterwards (--keep keeps it and prints where).
#
# Eigen: a system Eigen >= 3.4, else the cmeel-eigen wheel of the active Python (see
# cmake/eigen_prefix.sh; --install-eigen pip-installs it if there is no Eigen at all).
# Exits non-zero if any step fails or the loop does not track.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
keep=0
install_eigen=()
for arg in "$@"; do
  case "$arg" in
    --keep) keep=1 ;;
    --install-eigen) install_eigen=(--install-eigen) ;;
    -h | --help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "build_and_run.sh: unknown argument '$arg' (valid: --keep, --install-eigen, --help)" >&2; exit 2 ;;
  esac
done

# shellcheck source=../../cmake/eigen_prefix.sh
. "$root/cmake/eigen_prefix.sh"
eigen=$(pi_robust_eigen_prefix_path ${install_eigen[@]+"${install_eigen[@]}"})

work=$(mktemp -d "${TMPDIR:-/tmp}/pi_robust_example.XXXXXX")
if [ "$keep" = 1 ]; then
  echo "build_and_run.sh: working directory $work"
else
  trap 'rm -rf "$work"' EXIT
fi
jobs=$(nproc 2>/dev/null || echo 2)
start=$(date +%s)

cmake -S "$root" -B "$work/project" -DPI_ROBUST_BUILD_PYTHON=OFF -DPI_ROBUST_BUILD_TESTS=OFF \
  ${eigen:+"-DCMAKE_PREFIX_PATH=$eigen"}
cmake --install "$work/project" --prefix "$work/prefix"

cmake -S "$here" -B "$work/example" -DCMAKE_BUILD_TYPE=Release \
  "-DCMAKE_PREFIX_PATH=$work/prefix${eigen:+;$eigen}"
cmake --build "$work/example" --parallel "$jobs"
"$work/example/paper_loop"
echo "build_and_run.sh: example built against the installed package and ran in $(($(date +%s) - start)) s"
