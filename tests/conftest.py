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

    factories = {
        "three_mass_chain": systems.three_mass_chain,
        "flexible_joint_arm": systems.flexible_joint_arm,
        "two_link_manipulator": systems.two_link_manipulator,
        "damped_two_mass": systems.damped_two_mass,
    }
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        futures = {name: pool.submit(lambda f=f: f().compile()) for name, f in factories.items()}
        return {name: fut.result() for name, fut in futures.items()}
