# The raw C++ loop benchmark (no Python). bench/run.py configures it as
#
#   cmake -S bench/cpp -B build/bench-cpp -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=<cmeel.prefix>
#
# Eigen: the system's, or the cmeel-eigen wheel's (pass its <site-packages>/cmeel.prefix as
# CMAKE_PREFIX_PATH). The pi_robust headers are taken from this checkout (../../cpp/include).
cmake_minimum_required(VERSION 3.18...3.31)
project(pi_robust_bench_cpp LANGUAGES CXX)

option(PI_ROBUST_BENCH_NATIVE "Compile with -march=native (off: the same flags as the Python extension)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

get_filename_component(PI_ROBUST_INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../../cpp/include" ABSOLUTE)
if(NOT EXISTS "${PI_ROBUST_INCLUDE_DIR}/pi_robust/simulation.hpp")
  message(FATAL_ERROR "pi_robust headers not found in ${PI_ROBUST_INCLUDE_DIR}")
endif()

# bench_loop: the raw C++ loop (bench/run.py); bench_lanes: the library's simulate_batch with
# BatchOptions::lanes = 1, 2, 4, 8 (issue 14, runs in SIMD lanes; built and run by hand).
set(PI_ROBUST_BENCH_TARGETS bench_loop bench_lanes bench_monitor)
add_executable(bench_loop bench_loop.cpp)
add_executable(bench_lanes bench_lanes.cpp)
# the fault monitor's cost in step() (bench/monitor.py)
add_executable(bench_monitor bench_monitor.cpp)

# The Python extension _core is built in Release with -O3 -ffp-contract=off (CMakeLists.txt at the
# top: the AVX-512 lane loops must fuse no multiply-add, so that every lane is bit-identical to the
# run alone); the same here, so the numbers are comparable. -march=native only on request.
string(TOUPPER "${CMAKE_BUILD_TYPE}" _bt)
set(_flags "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_bt}}")
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  if(NOT _flags MATCHES "-O3")
    string(APPEND _flags " -O3")
  endif()
  string(APPEND _flags " -ffp-contract=off")
  if(PI_ROBUST_BENCH_NATIVE)
    string(APPEND _flags " -march=native")
  endif()
endif()
string(STRIP "${_flags}" _flags)
foreach(_target IN LISTS PI_ROBUST_BENCH_TARGETS)
  target_compile_features(${_target} PRIVATE cxx_std_17)
  target_include_directories(${_target} PRIVATE "${PI_ROBUST_INCLUDE_DIR}")
  target_link_libraries(${_target} PRIVATE Eigen3::Eigen)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${_target} PRIVATE -O3 -ffp-contract=off)
    if(PI_ROBUST_BENCH_NATIVE)
      target_compile_options(${_target} PRIVATE -march=native)
    endif()
  endif()
  target_compile_definitions(${_target} PRIVATE "PI_ROBUST_BENCH_FLAGS=\"${_flags}\"")
endforeach()

