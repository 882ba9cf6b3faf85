"""Generate a model's C++ header from its symbolic description, export a controller designed in
Python, and run both in a plain C++ loop (examples/generated_cpp/main.cpp).
Run: python examples/generated_cpp/run.py [--build DIR]"""

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import pi_robust as pr
from pi_robust import codegen, systems

HERE = Path(__file__).resolve().parent


def main(build: Path, t_final: float = 4.0) -> dict:
    build.mkdir(parents=True, exist_ok=True)
    system = systems.damped_two_mass()
    header = codegen.generate_header(system)
    (build / "model.hpp").write_text(
        header + f"\nnamespace example {{ using Model = pi_robust::generated::{system.name}; }}\n")
    plant = system.compile()  # only to design against the same model in Python
    ctrl = pr.IoLinearizingController(plant, [(-8, -8)], observer_bandwidth=120.0, reference=(0.2,))
    design = ctrl.export_design(build / "design.txt", sample_time=1e-4)
    exe = build / "generated_loop"
    includes = [f"-I{pr.get_include()}", f"-I{codegen.eigen_include()}", f"-I{build}"]
    cxx = codegen._compiler()
    subprocess.run([*cxx, "-O2", "-std=c++17", *includes, str(HERE / "main.cpp"), "-o", str(exe)], check=True)
    out = subprocess.run([str(exe), str(design), str(t_final)], check=True, capture_output=True, text=True).stdout
    print(out, end="")
    error = float(re.search(r"max tracking error over the second half: (\S+)", out).group(1))
    latency = float(re.search(r"mean step latency: (\S+) ns", out).group(1))
    return {"max_tracking_error": error, "step_latency_ns": latency}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build", type=Path, default=Path(tempfile.mkdtemp(prefix="pi_robust_gen_")))
    main(parser.parse_args().build)
