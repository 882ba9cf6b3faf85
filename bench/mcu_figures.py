"""The exported C controller (pi_robust.export_c) on an emulated Cortex-M4F: code size, stack use
and instructions per step of the paper's controller and the magnetic levitation, in float and
double (bench/README.md, "The controller on a microcontroller").

The C file is cross-compiled with PyPI's ziglang (``zig cc -target thumb-freestanding-eabihf
-mcpu=cortex_m4+vfp4d16sp -O2 -ffp-contract=off``: thumb-2, the single-precision FPU, hard-float
ABI; double arithmetic and the math functions from zig's compiler-rt) and run in PyPI's unicorn
(Cortex-M4 model). Code size: the sections of the controller's object file (.text, .rodata, .data,
.bss); stack: the deepest byte written below the stack pointer of a call of ``<prefix>_step``
(the stack painted before it); instructions: unicorn's code hook counted over one call. The
same module is what tests/test_export_c.py runs in the emulator.

    python bench/mcu_figures.py [--samples N] [--markdown]
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: zig's target: thumb-2 for a Cortex-M4 with its FPv4-SP FPU (the "F"), hard-float ABI.
TARGET = ["-target", "thumb-freestanding-eabihf", "-mcpu=cortex_m4+vfp4d16sp"]
#: Optimization and the floating-point model of the cross build: no contraction into fused
#: multiply-adds (the host build uses the same flag, so that both round the same way).
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]

#: A freestanding target has no libc headers: the declarations of the <math.h> functions an
#: export may call, whose definitions zig's compiler-rt links (it has sqrt, sin, cos, tan, exp,
#: exp2, log, log2, log10, floor, ceil, trunc, round, fmod, fma, fmin, fmax and their float
#: versions; fabs is the compiler's builtin; a model that needs another libm function links only
#: with a libm of the target).
MATH_H = """/* <math.h> for the freestanding emulator build (bench/mcu_figures.py): declarations only. */
#ifndef MCU_MATH_H
#define MCU_MATH_H
#define HUGE_VAL (__builtin_huge_val())
#define HUGE_VALF (__builtin_huge_valf())
#define isfinite(x) __builtin_isfinite(x)
#define fabs(x) __builtin_fabs(x)
#define fabsf(x) __builtin_fabsf(x)
""" + "".join(f"double {f}(double);\nfloat {f}f(float);\n" for f in (
    "sqrt", "sin", "cos", "tan", "exp", "exp2", "log", "log2", "log10", "floor", "ceil", "trunc", "round")) + \
    "".join(f"double {f}(double, double);\nfloat {f}f(float, float);\n" for f in ("fmod", "fmin", "fmax")) + """#endif
"""

RAM, RAM_SIZE = 0x20000000, 0x10000  # the emulated SRAM: the stack at its top
RETURN = 0x0000FFF0  # where the step "returns" to (the emulation stops there)
PAINT = 0xA5


def zig(*args, cwd=None, env=None):
    """Runs ``python -m ziglang`` (the test extra's ziglang)."""
    proc = subprocess.run([sys.executable, "-m", "ziglang", *args], cwd=cwd, capture_output=True, text=True,
                          env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"zig {' '.join(args)} failed:\n{proc.stderr}")
    return proc


def harness_source(prefix: str) -> str:
    """The firmware around the step for the emulator: the state, y and u in RAM, an entry point."""
    return f"""#include "{prefix}.h"
{prefix}_state harness_state;
{prefix}_real harness_y[{prefix.upper()}_NM];
{prefix}_real harness_u[{prefix.upper()}_NU];
void _start(void);
void _start(void) {{
  {prefix}_init(&harness_state);
  for (;;) {{
  }}
}}
"""


class Target:
    """One exported controller cross-compiled for the Cortex-M4F (object and linked image)."""

    def __init__(self, directory: Path, prefix: str, precision: str):
        directory = Path(directory)
        self.prefix, self.precision = prefix, precision
        inc = directory / "mcu_include"
        inc.mkdir(exist_ok=True)
        (inc / "math.h").write_text(MATH_H)
        (directory / f"{prefix}_harness.c").write_text(harness_source(prefix))
        common = [*TARGET, *CFLAGS, f"-I{inc}", f"-I{directory}"]
        self.object = directory / f"{prefix}.m4.o"
        zig("cc", *common, "-c", str(directory / f"{prefix}.c"), "-o", str(self.object))
        self.elf = directory / f"{prefix}.m4.elf"
        zig("cc", *common, "-Wl,--gc-sections", str(directory / f"{prefix}.c"),
            str(directory / f"{prefix}_harness.c"), "-o", str(self.elf))

    def sizes(self) -> dict:
        """Bytes per section kind of the controller's object file (and of the linked image,
        which adds the compiler-rt routines it calls: soft double, math functions)."""
        from elftools.elf.elffile import ELFFile

        def tally(path):
            out = {"text": 0, "rodata": 0, "data": 0, "bss": 0}
            with open(path, "rb") as fh:
                for sec in ELFFile(fh).iter_sections():
                    if not sec["sh_flags"] & 0x2:  # SHF_ALLOC
                        continue
                    name = sec.name
                    for kind in out:
                        if name.startswith(f".{kind}"):
                            out[kind] += sec["sh_size"]
            return out

        return {"object": tally(self.object), "image": tally(self.elf)}


class Emulator:
    """The linked image in unicorn's Cortex-M4: init, reset and step called as the firmware
    would, y and u through the harness's arrays."""

    def __init__(self, target: Target):
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
        from unicorn.arm_const import UC_CPU_ARM_CORTEX_M4

        self.target = target
        self.fmt = "f" if target.precision == "float" else "d"
        self.width = 4 if target.precision == "float" else 8
        with open(target.elf, "rb") as fh:
            elf = ELFFile(fh)
            segments = [(s["p_vaddr"], s["p_memsz"], s.data()) for s in elf.iter_segments()
                        if s["p_type"] == "PT_LOAD"]
            self.symbols = {s.name: s["st_value"] for s in elf.get_section_by_name(".symtab").iter_symbols()}
        uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M4)
        lo = min(a for a, _, _ in segments) & ~0xFFFF
        hi = (max(a + n for a, n, _ in segments) + 0xFFFF) & ~0xFFFF
        if lo <= RETURN < hi or hi > RAM:
            raise RuntimeError(f"unexpected image layout {lo:#x}..{hi:#x}")
        uc.mem_map(0, hi)  # the return address page and the image
        uc.mem_map(RAM, RAM_SIZE)
        for addr, size, data in segments:
            uc.mem_write(addr, data + bytes(size - len(data)))
        self.uc = uc
        p = target.prefix
        self.state, self.y, self.u = (self.symbols[n] for n in ("harness_state", "harness_y", "harness_u"))
        self.fn = {n: self.symbols[f"{p}_{n}"] for n in ("init", "reset", "step")}
        self.count = 0
        self.call("init", self.state)

    def call(self, name, *args, count=False, paint=False):
        """Calls a function of the image with pointer arguments; returns r0 (and, with
        `paint`, the stack bytes it used)."""
        from unicorn import UC_HOOK_CODE
        from unicorn.arm_const import UC_ARM_REG_LR, UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2, UC_ARM_REG_SP

        uc = self.uc
        top = RAM + RAM_SIZE
        if paint:
            uc.mem_write(RAM, bytes([PAINT]) * RAM_SIZE)
        for reg, value in zip((UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2), args):
            uc.reg_write(reg, value)
        uc.reg_write(UC_ARM_REG_SP, top)
        uc.reg_write(UC_ARM_REG_LR, RETURN | 1)
        hook = None
        if count:
            self.count = 0

            def tick(_uc, _addr, _size, _data):
                self.count += 1

            hook = uc.hook_add(UC_HOOK_CODE, tick)
            uc.ctl_flush_tb()  # code translated before the hook existed would not call it
        try:
            uc.emu_start(self.fn[name] | 1, RETURN)
        finally:
            if hook is not None:
                uc.hook_del(hook)
                uc.ctl_flush_tb()
        used = None
        if paint:
            mem = bytes(uc.mem_read(RAM, RAM_SIZE))
            untouched = len(mem) - len(mem.lstrip(bytes([PAINT])))
            used = RAM_SIZE - untouched
        return uc.reg_read(UC_ARM_REG_R0), used

    def _write(self, addr, values):
        self.uc.mem_write(addr, struct.pack(f"<{len(values)}{self.fmt}", *values))

    def _read(self, addr, n):
        return np.array(struct.unpack(f"<{n}{self.fmt}", bytes(self.uc.mem_read(addr, n * self.width))))

    def reset(self, y):
        self._write(self.y, list(y))
        self.call("reset", self.state, self.y)

    def step(self, y, nu, *, measure=False):
        """One step: (u, status) and, with `measure`, (instructions, stack bytes) of the call."""
        self._write(self.y, list(y))
        status, stack = self.call("step", self.state, self.y, self.u, count=measure, paint=measure)
        u = self._read(self.u, nu)
        return (u, status, (self.count, stack)) if measure else (u, status)

    def run(self, ys, nu):
        """Reset at ys[0] (NaN as 0) and step through every sample: (u per sample, status)."""
        self.reset(np.nan_to_num(ys[0]))
        out = [self.step(y, nu) for y in ys]
        return np.array([u for u, _ in out]), np.array([s for _, s in out])


# ---- the figures ------------------------------------------------------------------------------


def designs():
    """The two exported designs of the figures: the paper's controller (sample time 1e-4 s) and
    the magnetic levitation (examples/magnetic_levitation.py's poles, 1e-4 s)."""
    import pi_robust as pr
    from pi_robust import systems

    plant = systems.magnetic_levitation().compile()
    return {
        "paper (ThreeMassChain, PI, ZOH)": (pr.paper_controller("pi"), 1e-4),
        "paper (ThreeMassChain, PI, current)": (pr.paper_controller("pi", observer_form="current"), 1e-4),
        "magnetic levitation (PI, current)": (pr.IoLinearizingController(
            plant, [(-40.0,) * 3], observer_form="current", observer_bandwidth=400.0, reference=[0.012]), 1e-4),
    }


def figures(samples: int = 5, warmup: int = 45) -> list:
    """Code size, stack and instructions per step for every design of `designs` in float and
    double: the instructions and stack of steps `warmup` .. `warmup + samples - 1` of a sampled
    closed-loop run's measurements (pi_robust.simulate from the plant's default state)."""
    import warnings

    import pi_robust as pr

    rows = []
    for name, (ctrl, ts) in designs().items():
        for precision in ("float", "double"):
            with tempfile.TemporaryDirectory() as tmp:
                tmp = Path(tmp)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    ctrl.export_c(tmp, ts, precision=precision, prefix="ctl")
                t0 = time.perf_counter()
                target = Target(tmp, "ctl", precision)
                build_s = time.perf_counter() - t0
                emu = Emulator(target)
                plant = ctrl.plant
                # the measurements of a sampled closed-loop run from the plant's default state
                res = pr.simulate(plant, ctrl, t_final=(warmup + samples) * ts, dt=ts, sample_time=ts)
                ys = np.array([plant.measure(x) for x in res.x.T[:warmup + samples]])
                emu.reset(ys[0])
                for y in ys[:warmup]:
                    emu.step(y, plant.n_inputs)
                counts, stacks = [], []
                for y in ys[warmup:]:
                    _, _, (n, stack) = emu.step(y, plant.n_inputs, measure=True)
                    counts.append(n)
                    stacks.append(stack)
                rows.append({"design": name, "precision": precision, "sizes": target.sizes(),
                             "stack_bytes": max(stacks), "instructions_per_step": [min(counts), max(counts)],
                             "cross_compile_s": round(build_s, 2)})
                print(json.dumps(rows[-1]), file=sys.stderr)
    return rows


def float32_scan(sample_times=(1e-4, 5e-5, 2e-5), bandwidths=(500.0, 1000.0), t_final=0.04) -> list:
    """What float32 does to the paper's controller (PI observers) against sample time and
    observer bandwidth, per observer form: the float export's u against the C++ step's (double)
    on the recorded measurements of a sampled closed-loop run (the paper's disturbances, x0 = 0),
    the largest deviation per input relative to that input's largest magnitude; next to it the
    figure export_c warns on (pi_robust.export_c.float32_observer_error, largest over the
    observers)."""
    import ctypes
    import warnings

    import pi_robust as pr
    from pi_robust import export_c as ec

    rows = []
    for ts in sample_times:
        n = int(round(t_final / ts))
        for bw in bandwidths:
            for form in ("zoh", "current"):
                ctrl = pr.paper_controller("pi", observer_form=form, observer_bandwidth=bw)
                try:
                    res = pr.simulate(ctrl.plant, ctrl, t_final=n * ts, dt=ts, sample_time=ts,
                                      disturbance=[5.0, pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)])
                except pr.SimulationDiverged:
                    rows.append({"sample_time": ts, "bandwidth": bw, "form": form, "error": None})
                    continue
                ys = np.array([ctrl.plant.measure(x) for x in res.x.T[:n]])
                core = ctrl.to_core(ts)
                core.reset(ys[0])
                want = np.array([core.step(y) for y in ys])
                with tempfile.TemporaryDirectory() as tmp:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", RuntimeWarning)
                        ctrl.export_c(tmp, ts, precision="float", prefix="f32")
                    lib = Path(tmp) / "libf32.so"
                    subprocess.run(["gcc", *CFLAGS, "-shared", "-fPIC", "-o", str(lib), str(Path(tmp) / "f32.c"),
                                    "-lm"], check=True)
                    so = ctypes.CDLL(str(lib))
                    state = ctypes.create_string_buffer(4096)
                    arr = ctypes.c_float * 3
                    so.f32_init(state)
                    so.f32_reset(state, arr(*ys[0]))
                    got = []
                    for y in ys:
                        u = (ctypes.c_float * 2)()
                        so.f32_step(state, arr(*y), u)
                        got.append(u[:])
                got = np.array(got)
                err = (np.abs(got - want).max(axis=0) / np.abs(want).max(axis=0)).tolist()
                warn = max(e["error"] for e in ec.float32_observer_error(ctrl, ts))
                rows.append({"sample_time": ts, "bandwidth": bw, "form": form, "error_u1": err[0],
                             "error_u2": err[1], "observer_figure": warn})
                print(json.dumps(rows[-1]), file=sys.stderr)
    return rows


def markdown(rows) -> str:
    lines = ["| design | precision | .text | .rodata | .data + .bss | linked image .text (with compiler-rt) | "
             "stack per step | instructions per step |", "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        o, i = r["sizes"]["object"], r["sizes"]["image"]
        lo, hi = r["instructions_per_step"]
        lines.append(f"| {r['design']} | {r['precision']} | {o['text']} B | {o['rodata']} B | {o['data'] + o['bss']} B | "
                     f"{i['text']} B | {r['stack_bytes']} B | {lo if lo == hi else f'{lo}-{hi}'} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=5, help="steps measured per design (default 5)")
    parser.add_argument("--markdown", action="store_true", help="print the table in Markdown")
    parser.add_argument("--float32", action="store_true",
                        help="instead: the float32 error of the paper's controller against sample time and bandwidth")
    parser.add_argument("--t-final", type=float, default=0.04,
                        help="with --float32: the length of the recorded run [s] (default 0.04)")
    args = parser.parse_args(argv)
    if not args.t_final > 0:
        parser.error(f"--t-final must be > 0, got {args.t_final}")
    if args.float32:
        print(json.dumps(float32_scan(t_final=args.t_final), indent=1))
        return
    rows = figures(args.samples)
    print(markdown(rows) if args.markdown else json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
