"""From "here are my equations" to plots, for a newcomer.

A pendulum driven by a motor torque u, with viscous friction and an unknown load torque d:

    m l^2 theta'' = -m g l sin(theta) - b theta' + u + d

Only the angle is measured. We want theta to follow 0.8 rad despite d.
Run: python examples/walkthrough.py [--out DIR]
"""

import argparse
from pathlib import Path

import sympy as sp

import pi_robust as pr
from pi_robust.plotting import plot_disturbances, plot_tracking
from pi_robust.symbolic import mechanical_system


def main(out: Path) -> dict:
    # 1. Write the equations with sympy symbols: displacements, velocities, inputs, parameters.
    theta, omega, u = sp.symbols("theta omega u")
    m, l, g, b = sp.symbols("m l g b")
    accel = (-m * g * l * sp.sin(theta) - b * omega + u) / (m * l**2)

    # 2. Describe it as a mechanical system (eq. 19): q'' = a(q, q') + G u + E d.
    system = mechanical_system([theta], [omega], [accel], inputs=[u], outputs=[theta],
                               disturbance_matrix=[[1 / (m * l**2)]],
                               params={m: 0.4, l: 0.3, g: 9.81, b: 0.02}, name="Pendulum")

    # 3. What the method needs, derived for you (eq. 3-5).
    print("relative degree:", system.relative_degree)           # (2,)
    print("decoupling matrix Gamma(x):", system.decoupling_matrix)
    print("alpha(x):", system.alpha)
    print("zero dynamics dimension:", system.zero_dynamics_dimension)
    print("transformed disturbance:", system.transformed_disturbance)
    print(system.check_regularity({theta: (-3.2, 3.2), omega: (-10, 10)}, samples=200))

    # 4. Compile: C++ code generated from the expressions, built once and cached.
    plant = system.compile()
    print("generated C++ header:", plant.header_path)

    # 5. Design and simulate both controllers under the same (unknown to them) disturbance.
    disturbance = [pr.Constant(0.3) + pr.Sine(0.2, 6.0)]
    runs = {}
    for observer, label in (("pi", "PI-observer"), ("luenberger", "classical")):
        ctrl = pr.IoLinearizingController(plant, [(-8, -8)], observer=observer, observer_bandwidth=150.0,
                                          reference=(0.8,), reference_shaper=15.0)
        runs[label] = pr.simulate(plant, ctrl, t_final=3.0, dt=1e-4, disturbance=disturbance, record_every=10)

    # 6. Numbers and plots.
    metrics = {label: r.metrics(settling_time=1.5) for label, r in runs.items()}
    for label, m_ in metrics.items():
        print(f"{label:12s} max |theta - 0.8| after 1.5 s = {m_['max_abs_tracking_error'][0]:.2e} rad")
    out.mkdir(parents=True, exist_ok=True)
    plot_tracking(runs).savefig(out / "walkthrough_tracking.png")
    plot_disturbances(runs["PI-observer"]).savefig(out / "walkthrough_disturbance.png")
    print("figures in", out)
    return metrics


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--out", type=Path, default=Path("walkthrough-results"))
    main(parser.parse_args().out)
