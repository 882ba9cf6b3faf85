#pragma once
// The compiler attributes the loops' inlining rests on (GCC, Clang; nothing elsewhere).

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
