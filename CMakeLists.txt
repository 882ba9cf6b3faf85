cmake_minimum_required(VERSION 3.18...3.31)

if(DEFINED SKBUILD_PROJECT_NAME)
  project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)
else()
  project(pi_robust VERSION 0.1.0 LANGUAGES CXX)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

if(DEFINED SKBUILD)
  set(_pi_robust_python_default ON)
else()
  set(_pi_robust_python_default OFF)
endif()
option(PI_ROBUST_BUILD_PYTHON "Build the pybind11 extension pi_robust._core" ${_pi_robust_python_default})
option(PI_ROBUST_BUILD_TESTS "Build the C++ tests (ctest)" OFF)

# Eigen: from the system, or (pip builds) from the cmeel-eigen wheel, whose CMake config lives
# under <site-packages>/cmeel.prefix -- a prefix CMake does not search by itself.
function(_pi_robust_add_cmeel_prefixes python)
  execute_process(
    COMMAND "${python}" -c
            "import os, sys; print(';'.join(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))))"
    OUTPUT_VARIABLE _prefixes
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(CMAKE_PREFIX_PATH ${CMAKE_PREFIX_PATH} ${_prefixes} PARENT_SCOPE)
endfunction()

if(PI_ROBUST_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  _pi_robust_add_cmeel_prefixes("${Python_EXECUTABLE}")
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
else()
  # A C++-only build (tests, cmake --install): a system Eigen first; failing that, the
  # cmeel-eigen wheel of the Python found on the system (e.g. an activated venv).
  find_package(Eigen3 3.4 QUIET NO_MODULE)
  if(NOT Eigen3_FOUND)
    find_package(Python 3.9 COMPONENTS Interpreter)
    if(Python_Interpreter_FOUND)
      _pi_robust_add_cmeel_prefixes("${Python_EXECUTABLE}")
    endif()
    find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  endif()
endif()

# Where the C++ package is installed: the usual GNU layout for `cmake --install`; inside the
# Python package for a wheel (scikit-build-core installs relative to the wheel's platlib), so a
# pip install carries <site-packages>/pi_robust/include and .../pi_robust/share/cmake/pi_robust.
if(DEFINED SKBUILD)
  set(PI_ROBUST_INSTALL_INCLUDEDIR "pi_robust/include")
  set(PI_ROBUST_INSTALL_CMAKEDIR "pi_robust/share/cmake/pi_robust")
else()
  set(PI_ROBUST_INSTALL_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}")
  set(PI_ROBUST_INSTALL_CMAKEDIR "${CMAKE_INSTALL_DATADIR}/cmake/pi_robust")
endif()

# The header-only core.
add_library(pi_robust INTERFACE)
add_library(pi_robust::pi_robust ALIAS pi_robust)
target_compile_features(pi_robust INTERFACE cxx_std_17)
target_include_directories(pi_robust INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${PI_ROBUST_INSTALL_INCLUDEDIR}>)
find_package(Threads REQUIRED)  # the batch runner (batch.hpp) uses std::thread
target_link_libraries(pi_robust INTERFACE Eigen3::Eigen Threads::Threads)

# The installable CMake package: find_package(pi_robust) -> pi_robust::pi_robust.
install(DIRECTORY cpp/include/pi_robust
        DESTINATION "${PI_ROBUST_INSTALL_INCLUDEDIR}"
        FILES_MATCHING PATTERN "*.hpp")
install(TARGETS pi_robust EXPORT pi_robustTargets)
install(EXPORT pi_robustTargets
        NAMESPACE pi_robust::
        FILE pi_robustTargets.cmake
        DESTINATION "${PI_ROBUST_INSTALL_CMAKEDIR}")
configure_package_config_file(cmake/pi_robustConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/pi_robustConfig.cmake"
  INSTALL_DESTINATION "${PI_ROBUST_INSTALL_CMAKEDIR}")
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/pi_robustConfigVersion.cmake"
  VERSION "${PROJECT_VERSION}"
  COMPATIBILITY SameMinorVersion
  ARCH_INDEPENDENT)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/pi_robustConfig.cmake"
              "${CMAKE_CURRENT_BINARY_DIR}/pi_robustConfigVersion.cmake"
        DESTINATION "${PI_ROBUST_INSTALL_CMAKEDIR}")

if(PI_ROBUST_BUILD_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB _pi_robust_binding_sources CONFIGURE_DEPENDS cpp/bindings/*.cpp)
  # No link-time optimization (pybind11_add_module adds -flto unless this is defined). Measured on
  # the lane loops (bench/cpp/bench_lanes, 256 runs, 1 thread, same flags otherwise): with -flto
  # W = 2/4/8 took 235/124/180 ns per run-step, without it 181/97/139; the runs alone were
  # unchanged (334 against 324). The generated models (pi_robust.codegen) are built without it too.
  if(NOT DEFINED CMAKE_INTERPROCEDURAL_OPTIMIZATION)
    set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
  endif()
  pybind11_add_module(_core ${_pi_robust_binding_sources})
  # The small glue units (the module, the signals, the observers', the monitor's and the
  # integrators' bindings) in one unity unit: each alone pays pybind11's and Eigen's parsing
  # (about 10 s at -O3); measured on g++ 12, four of them took 48 s one by one and 21 s as one.
  # The units with the loops stay apart, to compile in parallel.
  set_source_files_properties(cpp/bindings/module.cpp cpp/bindings/bind_signals.cpp cpp/bindings/bind_fdi.cpp
                              cpp/bindings/bind_pi_observer.cpp cpp/bindings/bind_input_integrators.cpp
                              PROPERTIES UNITY_GROUP glue)
  set_target_properties(_core PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  target_link_libraries(_core PRIVATE pi_robust)
  target_compile_definitions(_core PRIVATE PI_ROBUST_VERSION="${PROJECT_VERSION}")
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    # -ffp-contract=off: the AVX-512 lane loops (lanes.hpp) must not fuse multiply-adds that the
    # portable scalar code computes as two roundings, so that every lane is bit-identical to it.
    target_compile_options(_core PRIVATE -O3 -Wall -Wextra -ffp-contract=off)
  endif()
  install(TARGETS _core DESTINATION pi_robust)
  # The binding templates, for models generated at run time (pi_robust.codegen).
  install(DIRECTORY cpp/bindings/
          DESTINATION "${PI_ROBUST_INSTALL_INCLUDEDIR}/pi_robust_bindings"
          FILES_MATCHING PATTERN "*.hpp")
  # The binding templates precompiled (g++ only): a generated model's libraries start with
  # `#include "erased.hpp"`, and pi_robust.codegen puts this folder first on their include path
  # when they are built with the flags below (the loops parts' defaults) and the installed headers
  # and Eigen are the ones its manifest names; otherwise g++ is not shown it. Measured on a 3-state
  # model's first library (2026-12-25, g++ 12, five rounds in turn): 5.1-6.2 s with it against
  # 5.7-7.6 s without, the same object code byte for byte. These flags are codegen's _FLAGS with
  # the loops parts' -O2 (tests/test_codegen.py fails when the two differ).
  option(PI_ROBUST_GENERATED_PCH "Precompile the binding templates for generated models (g++)" ON)
  if(PI_ROBUST_GENERATED_PCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    set(_pi_robust_generated_flags -O2 -std=c++17 -fPIC -fvisibility=hidden -ffp-contract=off -DNDEBUG
        [=[-DPI_ROBUST_VERSION="gen"]=])
    list(JOIN _pi_robust_generated_flags " " _pi_robust_generated_flags_line)
    file(GLOB _pi_robust_headers CONFIGURE_DEPENDS cpp/include/pi_robust/*.hpp cpp/bindings/*.hpp)
    set(_pi_robust_pch "${CMAKE_CURRENT_BINARY_DIR}/pi_robust_pch")
    add_custom_command(
      OUTPUT "${_pi_robust_pch}/erased.hpp.gch" "${_pi_robust_pch}/manifest.txt"
      COMMAND "${CMAKE_COMMAND}" -E make_directory "${_pi_robust_pch}"
      COMMAND "${CMAKE_CXX_COMPILER}" ${_pi_robust_generated_flags}
              "-I${CMAKE_CURRENT_SOURCE_DIR}/cpp/include" "-I${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings"
              "-I$<JOIN:$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>,;-I>"
              -x c++-header "${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/erased.hpp"
              -o "${_pi_robust_pch}/erased.hpp.gch"
      COMMAND "${CMAKE_COMMAND}" "-DOUT=${_pi_robust_pch}/manifest.txt" "-DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}"
              "-DCOMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION} ${CMAKE_CXX_COMPILER}"
              "-DFLAGS=${_pi_robust_generated_flags_line}"
              "-DEIGEN_DIRS=$<JOIN:$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>,|>"
              -P "${CMAKE_CURRENT_SOURCE_DIR}/cmake/pi_robust_pch_manifest.cmake"
      DEPENDS ${_pi_robust_headers} "${CMAKE_CURRENT_SOURCE_DIR}/cmake/pi_robust_pch_manifest.cmake"
      COMMENT "Precompiling the binding templates for generated models"
      VERBATIM COMMAND_EXPAND_LISTS)
    add_custom_target(pi_robust_generated_pch ALL
                      DEPENDS "${_pi_robust_pch}/erased.hpp.gch" "${_pi_robust_pch}/manifest.txt")
    install(FILES "${_pi_robust_pch}/erased.hpp.gch" "${_pi_robust_pch}/manifest.txt"
            DESTINATION "${PI_ROBUST_INSTALL_INCLUDEDIR}/pi_robust_pch")
  endif()
endif()

if(PI_ROBUST_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
