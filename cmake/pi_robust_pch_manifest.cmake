# Writes the manifest of the precompiled erased.hpp (CMakeLists.txt, PI_ROBUST_GENERATED_PCH):
# the compiler and flags it was built with and the SHA-256 of every header of the package, which
# pi_robust.codegen compares with the installed headers before it uses it. Run with cmake -P:
#   -DOUT=<file> -DSOURCE_DIR=<checkout> -DCOMPILER=<id version path> -DFLAGS=<the flags, one line>
#   -DEIGEN_DIRS=<Eigen's include directories, separated by |>
# Eigen is named by the SHA-256 of its Macros.h (which holds its version): the precompiled header
# holds the Eigen the package was built with, and a model built with it must not get another
# Eigen than one built without it.
file(GLOB _own RELATIVE "${SOURCE_DIR}/cpp/include" "${SOURCE_DIR}/cpp/include/pi_robust/*.hpp")
file(GLOB _bindings RELATIVE "${SOURCE_DIR}/cpp/bindings" "${SOURCE_DIR}/cpp/bindings/*.hpp")
set(_text "# pi_robust: the precompiled erased.hpp of the generated models' libraries, built with\n")
string(APPEND _text "compiler ${COMPILER}\nflags ${FLAGS}\n")
foreach(_name IN LISTS _own)
  file(SHA256 "${SOURCE_DIR}/cpp/include/${_name}" _sha)
  string(APPEND _text "header ${_name} ${_sha}\n")
endforeach()
foreach(_name IN LISTS _bindings)
  file(SHA256 "${SOURCE_DIR}/cpp/bindings/${_name}" _sha)
  string(APPEND _text "header bindings/${_name} ${_sha}\n")
endforeach()
string(REPLACE "|" ";" _eigen_dirs "${EIGEN_DIRS}")
foreach(_dir IN LISTS _eigen_dirs)
  if(EXISTS "${_dir}/Eigen/src/Core/util/Macros.h")
    file(SHA256 "${_dir}/Eigen/src/Core/util/Macros.h" _sha)
    string(APPEND _text "eigen ${_sha}\n")
    break()
  endif()
endforeach()
file(WRITE "${OUT}" "${_text}")
