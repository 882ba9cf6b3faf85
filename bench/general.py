"""A generated model of the general class (eq. 1) against the same model written by hand in C++,
and the cost of the state reconstruction in closed form against Newton's method (issue 11).

Generates the magnetic levitation's headers (closed form and Newton) into a build folder, builds
bench/cpp/bench_general.cpp with the flags of the generated extensions and prints the times per
RK4 step of the continuous loop (best of interleaved rounds) and their ratios.

Run: python bench/general.py [--build DIR] [--repeat N]
"""

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import codegen, systems

HERE = Path(__file__).resolve().parent


def main(build: Path, repeat: int = 5) -> dict:
    build.mkdir(parents=True, exist_ok=True)
    closed = systems.magnetic_levitation()
    newton = systems.magnetic_levitation()
    newton.name = "MagneticLevitationNewton"
    (build / "generated_closed.hpp").write_text(codegen.generate_header(closed))
    (build / "generated_newton.hpp").write_text(codegen.generate_header(newton, reconstruction="newton"))
    # the design: PI-observers at 300 rad/s, feedback poles (-30)^3, as examples/magnetic_levitation.py,
    # handed to C++ as a C++ user gets it (export_design; read by design_io.hpp). The controller
    # needs the compiled model (cached across sessions after the first build).
    ctrl = pr.IoLinearizingController(closed.compile(quiet=True), [(-30.0,) * 3], observer="pi",
                                      observer_bandwidth=300.0, reference=(0.008,))
    design = ctrl.export_design(build / "design.txt", 1e-4)
    exe = build / "bench_general"
    flags = [f for f in codegen._FLAGS if f not in ("-shared", "-fPIC", "-fvisibility=hidden")]
    includes = [f"-I{pr.get_include()}", f"-I{codegen.eigen_include()}", f"-I{build}", f"-I{HERE / 'cpp'}"]
    subprocess.run([*codegen._compiler(), *flags, *includes, str(HERE / "cpp" / "bench_general.cpp"), "-o", str(exe)],
                   check=True)
    out = subprocess.run([str(exe), str(design), str(repeat)], check=True, capture_output=True,
                         text=True).stdout
    res = json.loads(out)
    gaps = np.array(res["final_gap"])
    res["same_answer"] = bool(np.allclose(gaps, gaps[0], rtol=0, atol=1e-9))
    res["generated_closed_vs_hand"] = res["generated_closed_step_ns"] / res["hand_step_ns"]
    res["generated_newton_vs_hand"] = res["generated_newton_step_ns"] / res["hand_step_ns"]
    print(f"continuous loop, ns per RK4 step (best of {5 * repeat}): hand-written {res['hand_step_ns']:.1f}, "
          f"generated closed form {res['generated_closed_step_ns']:.1f} "
          f"({res['generated_closed_vs_hand']:.2f}x), generated Newton {res['generated_newton_step_ns']:.1f} "
          f"({res['generated_newton_vs_hand']:.2f}x)")
    print(f"reconstruction alone, ns: hand {res['reconstruct_hand_ns']:.1f}, closed form "
          f"{res['reconstruct_closed_ns']:.1f}, Newton (warm start) {res['reconstruct_newton_ns']:.1f}")
    print(f"final gaps agree to 1e-9: {res['same_answer']} {gaps.tolist()}")
    return res


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--build", type=Path, default=Path(tempfile.mkdtemp(prefix="pi_robust_bench_general_")))
    parser.add_argument("--repeat", type=int, default=5)
    ns = parser.parse_args()
    main(ns.build, ns.repeat)
