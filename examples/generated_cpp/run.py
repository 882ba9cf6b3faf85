"""Generate a model's C++ header from its symbolic description, export a controller designed in
Python, and run both in a plain C++ loop (examples/generated_cpp/main.cpp): no Python at run time.
Run: python examples/generated_cpp/run.py [--system NAME] [--build DIR]"""

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import pi_robust as pr
from pi_robust import codegen, systems

HERE = Path(__file__).resolve().parent

#: name: (system factory, compile options, feedback poles, observer bandwidth, reference offset from
#: the operating point's outputs, sample time, t_final, constant disturbances)
CASES = {
    "damped_two_mass": (systems.damped_two_mass, {}, [(-8, -8)], 120.0, (0.2,), 1e-4, 4.0, (3.0, 0.0)),
    "magnetic_levitation": (systems.magnetic_levitation, {}, [(-30,) * 3], 300.0, (-0.001,), 1e-4, 2.0, (0.1,)),
    "quadruple_tank": (systems.quadruple_tank, {}, [(-0.05,), (-0.05,)], 0.5, (1.0, 1.0), 0.1, 600.0, (2.0, -1.5)),
    "field_controlled_dc_motor": (systems.field_controlled_dc_motor, {"measured_states": ["i_a"]}, [(-20, -20)],
                                  200.0, (2.0,), 1e-4, 3.0, (0.2,)),
}


def main(build: Path, system: str = "damped_two_mass", t_final=None) -> dict:
    factory, options, poles, bandwidth, offset, ts, t_default, disturbance = CASES[system]
    build.mkdir(parents=True, exist_ok=True)
    sys_ = factory()
    header = codegen.generate_header(sys_, **options)
    (build / "model.hpp").write_text(
        header + f"\nnamespace example {{ using Model = pi_robust::generated::{sys_.name}; }}\n")
    plant = sys_.compile(**options)  # only to design against the same model in Python
    y0 = plant.output(plant.default_state)
    ctrl = pr.IoLinearizingController(plant, poles, observer_bandwidth=bandwidth,
                                      reference=tuple(y0 + offset))
    design = ctrl.export_design(build / "design.txt", sample_time=ts)
    exe = build / "generated_loop"
    includes = [f"-I{pr.get_include()}", f"-I{codegen.eigen_include()}", f"-I{build}"]
    cxx = codegen._compiler()
    subprocess.run([*cxx, "-O2", "-std=c++17", *includes, str(HERE / "main.cpp"), "-o", str(exe)], check=True)
    args = [str(exe), str(design), str(t_default if t_final is None else t_final), *map(str, disturbance)]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    print(out, end="")
    error = float(re.search(r"max tracking error over the second half: (\S+)", out).group(1))
    latency = float(re.search(r"mean step latency: (\S+) ns", out).group(1))
    flags = int(re.search(r"status flags seen: (\d+)", out).group(1))
    return {"max_tracking_error": error, "step_latency_ns": latency, "status_flags": flags}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--system", choices=sorted(CASES), default="damped_two_mass")
    parser.add_argument("--build", type=Path, default=Path(tempfile.mkdtemp(prefix="pi_robust_gen_")))
    ns = parser.parse_args()
    main(ns.build, ns.system)
