cmake_minimum_required(VERSION 3.18...3.31)

if(DEFINED SKBUILD_PROJECT_NAME)
  project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)
else()
  project(pi_robust VERSION 0.1.0 LANGUAGES CXX)
endif()

if(DEFINED SKBUILD)
  set(_pi_robust_python_default ON)
else()
  set(_pi_robust_python_default OFF)
endif()
option(PI_ROBUST_BUILD_PYTHON "Build the pybind11 extension pi_robust._core" ${_pi_robust_python_default})
option(PI_ROBUST_BUILD_TESTS "Build the C++ tests (ctest)" OFF)

# Eigen: from the system, or (pip builds) from the cmeel-eigen wheel, whose CMake config lives
# under <site-packages>/cmeel.prefix -- a prefix CMake does not search by itself.
if(PI_ROBUST_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
            "import os, sys; print(';'.join(os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix'))))"
    OUTPUT_VARIABLE _pi_robust_cmeel_prefixes
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  list(APPEND CMAKE_PREFIX_PATH ${_pi_robust_cmeel_prefixes})
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# The header-only core.
add_library(pi_robust INTERFACE)
add_library(pi_robust::pi_robust ALIAS pi_robust)
target_compile_features(pi_robust INTERFACE cxx_std_17)
target_include_directories(pi_robust INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(pi_robust INTERFACE Eigen3::Eigen)

if(PI_ROBUST_BUILD_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB _pi_robust_binding_sources CONFIGURE_DEPENDS cpp/bindings/*.cpp)
  pybind11_add_module(_core ${_pi_robust_binding_sources})
  target_link_libraries(_core PRIVATE pi_robust)
  target_compile_definitions(_core PRIVATE PI_ROBUST_VERSION="${PROJECT_VERSION}")
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(_core PRIVATE -O3 -Wall -Wextra)
  endif()
  install(TARGETS _core DESTINATION pi_robust)
endif()

if(PI_ROBUST_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
