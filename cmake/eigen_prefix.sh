# Sourced by tests/cpp/run.sh and examples/cpp/build_and_run.sh: where CMake finds Eigen >= 3.4
# for a C++-only build when the system has none.
#
# pi_robust_eigen_prefix_path [--install-eigen]
#   Prints the CMAKE_PREFIX_PATH entries (;-separated) under which Eigen's CMake config is
#   found: every <sys.path entry>/cmeel.prefix of the active Python ($PYTHON, else python3, else
#   python), where the cmeel-eigen wheel puts it. Prints nothing if there is none (a system
#   Eigen may still be found by CMake; if not, CMake's error names Eigen3).
#   With --install-eigen, if neither a system Eigen nor a cmeel.prefix is there, first runs
#   `python -m pip install "cmeel-eigen>=3.4"` into that Python's environment (what a fresh
#   CI venv, which gets cmeel-eigen only inside pip's isolated build environment, needs).

pi_robust_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3 python; do
    if [ -n "$candidate" ] && command -v "$candidate" >/dev/null 2>&1; then
      echo "$candidate"
      return 0
    fi
  done
  return 1
}

pi_robust_have_system_eigen() {
  local dir
  for dir in ${Eigen3_DIR:-} /usr/share/eigen3/cmake /usr/local/share/eigen3/cmake /usr/lib/cmake/eigen3 \
    /usr/local/lib/cmake/eigen3 /usr/lib/*/cmake/eigen3 /opt/homebrew/share/eigen3/cmake; do
    [ -f "$dir/Eigen3Config.cmake" ] && return 0
  done
  return 1
}

pi_robust_eigen_prefix_path() {
  local py prefixes
  py=$(pi_robust_python) || return 0
  prefixes=$("$py" -c "import os, sys; print(';'.join(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))))" 2>/dev/null || true)
  if [ -z "$prefixes" ] && [ "${1:-}" = --install-eigen ] && ! pi_robust_have_system_eigen; then
    echo "no Eigen found: installing cmeel-eigen into $("$py" -c 'import sys; print(sys.prefix)')" >&2
    "$py" -m pip install --quiet "cmeel-eigen>=3.4" >&2
    prefixes=$("$py" -c "import os, sys; print(';'.join(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))))" 2>/dev/null || true)
  fi
  echo "$prefixes"
}
