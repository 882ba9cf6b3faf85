# C++ unit tests (ctest), enabled by PI_ROBUST_BUILD_TESTS. Plain executables with the tiny
# check helper of test_support.hpp; each prints "name: N passed, N failed" and exits non-zero on
# any failed check. Run them all with tests/cpp/run.sh.

# -O1 by default: the tests run in 0.2 s, and their build is the cost (test_simulation.cpp
# 30.4 s at -O1 against 38.5 s at -O2, 2026-12-23); the arithmetic is the same at every level
# (-ffp-contract=off, no fast math), and the consumer example (examples/cpp) builds the headers
# at Release with warnings on. tests/cpp/run.sh --sanitize uses -O0 (a sanitized -O1 or -O2
# build of these Eigen-heavy files took g++ 12 tens of minutes to compile).
set(PI_ROBUST_TEST_OPTIMIZATION "-O1" CACHE STRING "Optimization flag of the C++ tests")
set(_pi_robust_test_options ${PI_ROBUST_TEST_OPTIMIZATION})
# The headers are compiled here as a user who includes them directly (not as a SYSTEM
# directory) would, with the strict warnings such projects use; a warning fails the build
# (PI_ROBUST_TEST_WERROR=OFF to only see them, e.g. with another compiler version).
option(PI_ROBUST_TEST_WERROR "Treat warnings in the C++ tests (and the headers they include) as errors" ON)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  list(APPEND _pi_robust_test_options -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion)
  # as the package builds: the AVX-512 lane loops fuse no multiply-add (test_lanes: bit-identical)
  list(APPEND _pi_robust_test_options -ffp-contract=off)
  if(PI_ROBUST_TEST_WERROR)
    list(APPEND _pi_robust_test_options -Werror)
  endif()
endif()

# The three tests the sanitized build leaves out (see below).
set(_pi_robust_unsanitizable test_chain_observer test_lanes test_no_malloc)

# pi_robust_add_test(name [NO_MALLOC] [COST n]): NO_MALLOC for a test that proves step()
# allocation-free with Eigen's runtime guard, which reports through eigen_assert, so the target
# keeps assertions on whatever the build type (-UNDEBUG after -DNDEBUG); COST orders ctest
# --parallel (highest first). A test this build leaves out (the sanitized build's three, or all
# but those three) is not added.
function(pi_robust_add_test name)
  cmake_parse_arguments(PARSE_ARGV 1 _arg "NO_MALLOC" "COST" "")
  list(FIND _pi_robust_unsanitizable ${name} _index)
  if((PI_ROBUST_TEST_SANITIZED AND _index GREATER -1) OR (PI_ROBUST_TEST_UNSANITIZABLE_ONLY AND _index EQUAL -1))
    return()
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE pi_robust::pi_robust)
  target_compile_options(${name} PRIVATE ${_pi_robust_test_options})
  if(_arg_NO_MALLOC)
    target_compile_definitions(${name} PRIVATE EIGEN_RUNTIME_NO_MALLOC)
    target_compile_options(${name} PRIVATE -UNDEBUG)
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES TIMEOUT 300)  # a guard against hangs (sanitized -O0 runs take minutes)
  if(DEFINED _arg_COST)
    set_tests_properties(${name} PROPERTIES COST ${_arg_COST})
  endif()
endfunction()

# Under the sanitizers (tests/cpp/run.sh --sanitize sets PI_ROBUST_TEST_SANITIZED) three tests are
# left out. Two, as what they run is run there by others and what they check is not what a
# sanitizer finds: test_chain_observer's observer updates run in every closed loop of
# test_simulation, and test_no_malloc counts heap allocations (under AddressSanitizer the
# allocator is the sanitizer's) in the loop test_simulation runs; their -O0 sanitized builds took
# 19 and 18 s, the run 18 s. The third, test_lanes (the batch's lane loops against the scalar
# loop), for the test command's 12 minutes: under ASan it ran 14.9 s after the two longest, on
# the critical path; the lane loops are not run under the sanitizers (pytest's test_lanes and the
# plain C++ run check them).
option(PI_ROBUST_TEST_SANITIZED "The C++ tests are built with sanitizers (leaves out three: see above)" OFF)
# The README's test command builds the sanitized tests and, beside them, only these three without
# sanitizers (tests/cpp/run.sh --unsanitizable): the nine others' plain -O1 build (102 s of g++,
# 2026-12-24) would run the same checks a second time. What the nine give up there: the warnings
# only g++'s optimizer raises (-Wmaybe-uninitialized and the like) in their own code; the headers
# are still compiled at -O1 with the strict warnings by the three. The -O1 build of all twelve is
# run.sh alone.
option(PI_ROBUST_TEST_UNSANITIZABLE_ONLY "Only the three tests the sanitized build leaves out" OFF)
if(PI_ROBUST_TEST_SANITIZED AND PI_ROBUST_TEST_UNSANITIZABLE_ONLY)
  message(FATAL_ERROR "PI_ROBUST_TEST_SANITIZED and PI_ROBUST_TEST_UNSANITIZABLE_ONLY exclude each other: "
                      "the sanitized build leaves out exactly the tests the other builds")
endif()

# COST: the longest under the sanitizers (-O0) first, test_simulation (26 s on 2026-12-22),
# test_fault_monitor (22 s), and test_lanes (16 s; not built there).
pi_robust_add_test(test_rk4)
pi_robust_add_test(test_chain_observer)
pi_robust_add_test(test_three_mass_chain)
pi_robust_add_test(test_controller)
pi_robust_add_test(test_simulation COST 30)
pi_robust_add_test(test_small_solve)
pi_robust_add_test(test_signal_grid)
pi_robust_add_test(test_lanes COST 20)
# "No heap allocation in step" on the paper's model.
pi_robust_add_test(test_no_malloc NO_MALLOC)
# The general class (model.hpp) on a hand-written model with an integrated zero dynamics; it
# also proves step() allocation-free there.
pi_robust_add_test(test_general_model NO_MALLOC)
# The fault monitor and the injected faults; also proves the monitored step() allocation-free.
pi_robust_add_test(test_fault_monitor NO_MALLOC COST 25)
# A dynamic extension's integrators and load_step; also proves SampledStep::step allocation-free.
pi_robust_add_test(test_input_integrators NO_MALLOC)
