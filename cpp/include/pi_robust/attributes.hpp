#pragma once
// The compiler attributes and pragmas the loops' inlining and unrolling rest on (GCC, Clang;
// nothing elsewhere).

// PI_ROBUST_FLATTEN inlines every call in the function it marks, recursively, except into a
// PI_ROBUST_NOINLINE one. In a program with more than one instantiation of the loop (the
// extension has two sinks), g++ 12's unit-growth limits left the law, the model's dynamics,
// SignalGrid::seek and Eigen's small kernels out of line, which made the continuous loop about
// 25 % slower (numbers at continuous_loop).
#if defined(__GNUC__) || defined(__clang__)
#define PI_ROBUST_FLATTEN __attribute__((flatten))
#define PI_ROBUST_NOINLINE __attribute__((noinline))
#else
#define PI_ROBUST_FLATTEN
#define PI_ROBUST_NOINLINE
#endif

// PI_ROBUST_UNROLL, before a loop whose trip count is a small compile-time constant once inlined
// (an observer's n), unrolls it completely at -O2, as -O3 does on its own. The generated models'
// loops parts are built at -O2; there the discrete observer update of the three-mass chain's three
// observers (3, 5 and 3 states) stayed in loops: its sampled step() ran 582 instructions a sample
// against the built-in's 241 (-O3; callgrind), and 314 unrolled, the same arithmetic in the same
// order (bench/README.md, 2026-12-25).
#if (defined(__GNUC__) && __GNUC__ >= 8) || defined(__clang__)
#define PI_ROBUST_UNROLL _Pragma("GCC unroll 16")
#else
#define PI_ROBUST_UNROLL
#endif
