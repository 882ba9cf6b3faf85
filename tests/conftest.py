import os
from concurrent.futures import ThreadPoolExecutor

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def compiled():
    """The example systems compiled once per session (in parallel; cached across sessions under
    $PI_ROBUST_CACHE_DIR or ~/.cache/pi_robust)."""
    from pi_robust import systems

    def newton_maglev():
        system = systems.magnetic_levitation()
        system.name = "MagneticLevitationNewton"
        return system.compile(reconstruction="newton", quiet=True)

    factories = {
        "three_mass_chain": lambda: systems.three_mass_chain().compile(quiet=True),
        "flexible_joint_arm": lambda: systems.flexible_joint_arm().compile(quiet=True),
        "two_link_manipulator": lambda: systems.two_link_manipulator().compile(quiet=True),
        "damped_two_mass": lambda: systems.damped_two_mass().compile(quiet=True),
        # the general class of eq. 1
        "magnetic_levitation": lambda: systems.magnetic_levitation().compile(quiet=True),
        "magnetic_levitation_newton": newton_maglev,
        "quadruple_tank": lambda: systems.quadruple_tank().compile(quiet=True),
        "dc_motor": lambda: systems.field_controlled_dc_motor().compile(quiet=True),
        "dc_motor_measured": lambda: systems.field_controlled_dc_motor().compile(measured_states=["i_a"], quiet=True),
        "three_mass_chain_general": lambda: systems.three_mass_chain().compile(
            structure="general", measured_states=["x2"], quiet=True),
    }
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        futures = {name: pool.submit(f) for name, f in factories.items()}
        return {name: fut.result() for name, fut in futures.items()}
