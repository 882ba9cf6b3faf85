"""pi_robust: robust control of input-output linearizable nonlinear systems with high-gain
PI-observers (Liu & Soeffker): exact IO linearization, one PI-observer per output chain that
estimates the transformed states and the lumped unknown input, and state feedback with
disturbance rejection v = -K x^ - d^. Design in Python (scipy), per-step work in C++."""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    from . import _core
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        f"pi_robust: the compiled extension pi_robust._core failed to import ({exc}); "
        "reinstall with `pip install .` from the source tree"
    ) from exc

from .batch import BatchResult, Scenario, simulate_batch
from .controller import IoLinearizingController, SampledStep, load_design
from .design import (
    chain_feedback_gains,
    discretize_observer,
    luenberger_gains,
    observer_poles,
    pi_observer_gains,
)
from .examples import PAPER, paper_controller, paper_example
from .models import ThreeMassChain
from .result import SimulationResult
from .signals import Constant, Signal, Sine, Step, Sum, Table
from . import interop  # python-control interop; imports python-control only when called
from .simulate import SimulationDiverged, simulate, simulate_open_loop
from . import analysis  # noqa: E402,F401  (pi_robust.analysis: stability analysis, issue 12)
from . import faults  # noqa: E402,F401  (pi_robust.faults: faults to inject)
from . import fdi  # noqa: E402,F401  (pi_robust.fdi: fault detection and isolation)

def get_include() -> str:
    """The directory of the C++ headers installed with the package (``#include <pi_robust/...>``)."""
    from .codegen import _own_headers

    return str(_own_headers()[0])


def get_cmake_dir() -> str:
    """The directory of ``pi_robustConfig.cmake``: pass it as ``-Dpi_robust_DIR=...`` (or put the
    package folder on ``CMAKE_PREFIX_PATH``) so ``find_package(pi_robust)`` finds the headers a pip
    install carries. Also printed by ``python -m pi_robust --cmakedir``."""
    from pathlib import Path

    return str(Path(__file__).resolve().parent / "share" / "cmake" / "pi_robust")


try:
    __version__ = _version("pi_robust")
except PackageNotFoundError:  # pragma: no cover
    __version__ = _core.__version__

__all__ = [
    "BatchResult",
    "Scenario",
    "simulate_batch",
    "Constant",
    "IoLinearizingController",
    "SampledStep",
    "PAPER",
    "Signal",
    "SimulationDiverged",
    "SimulationResult",
    "Sine",
    "Step",
    "Sum",
    "Table",
    "ThreeMassChain",
    "__version__",
    "chain_feedback_gains",
    "discretize_observer",
    "get_cmake_dir",
    "get_include",
    "load_design",
    "luenberger_gains",
    "observer_poles",
    "paper_controller",
    "paper_example",
    "pi_observer_gains",
    "simulate",
    "simulate_open_loop",
]
