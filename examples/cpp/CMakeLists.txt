# A stand-alone consumer of the installed pi_robust CMake package (cmake --install of the
# project, or the copy inside a pip-installed pi_robust). Configure with the install prefix and
# Eigen's prefix on CMAKE_PREFIX_PATH; examples/cpp/build_and_run.sh does all of it.
cmake_minimum_required(VERSION 3.18...3.31)
project(pi_robust_example LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(pi_robust 0.1 REQUIRED CONFIG)

add_executable(paper_loop main.cpp)
target_link_libraries(paper_loop PRIVATE pi_robust::pi_robust)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(paper_loop PRIVATE -Wall -Wextra)
endif()
