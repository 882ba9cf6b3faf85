import os
import sys
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor, as_completed

import matplotlib
import pytest

matplotlib.use("Agg")


#: The compiled models whose tests batch them (test_lanes): their batch parts are built with the
#: rest at the start, on both cores, instead of one at a time when a test first batches.
BATCHED = ("dc_motor", "magnetic_levitation_newton", "quadruple_tank", "piecewise_spring")


def piecewise_spring():
    """A spring whose stiffness doubles for x1 < 0 (a sympy Piecewise: a C++ ternary, so the
    model is not lane-capable; test_lanes batches it in the scalar loop)."""
    import sympy as sp

    from pi_robust.symbolic import ControlAffineSystem

    x1, x2, u = sp.symbols("x1 x2 u")
    return ControlAffineSystem(
        states=[x1, x2], inputs=[u], f=[x2, -sp.Piecewise((x1, x1 > 0), (2 * x1, True)) - x2], g=[[0], [1]],
        h=[x1], name="PiecewiseSpring")


def _factories():
    from pi_robust import systems

    def newton_maglev(**kw):
        system = systems.magnetic_levitation()
        system.name = "MagneticLevitationNewton"
        return system.compile(reconstruction="newton", **kw)

    # in build order: the models most tests use and the longest builds first
    return {
        "magnetic_levitation": lambda **kw: systems.magnetic_levitation().compile(**kw),
        "three_mass_chain": lambda **kw: systems.three_mass_chain().compile(**kw),
        "flexible_joint_arm": lambda **kw: systems.flexible_joint_arm().compile(**kw),
        "dc_motor": lambda **kw: systems.field_controlled_dc_motor().compile(**kw),
        "quadruple_tank": lambda **kw: systems.quadruple_tank().compile(**kw),
        "magnetic_levitation_newton": newton_maglev,
        "dc_motor_measured": lambda **kw: systems.field_controlled_dc_motor().compile(measured_states=["i_a"], **kw),
        "damped_two_mass": lambda **kw: systems.damped_two_mass().compile(**kw),
        "two_link_manipulator": lambda **kw: systems.two_link_manipulator().compile(**kw),
        "three_mass_chain_general": lambda **kw: systems.three_mass_chain().compile(
            structure="general", measured_states=["x2"], **kw),
        "piecewise_spring": lambda **kw: piecewise_spring().compile(**kw),
    }


def _build_all(quiet: bool, ready=None) -> dict:
    """Every model of _factories (and the batch parts of BATCHED), two builds at a time in the
    order of _factories; `ready(name)` is called as each model is loaded, and a BATCHED model's
    batch part is queued then."""
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        futures = {pool.submit(factory, quiet=quiet): name for name, factory in _factories().items()}
        models, batches = {}, []
        for fut in as_completed(futures):
            name = futures[fut]
            models[name] = fut.result()
            if ready is not None:
                ready(name)
            if name in BATCHED:
                batches.append(pool.submit(models[name].prepare_batch))
        for fut in batches:
            fut.result()
    return models


class _WhenBuilt(Mapping):
    """The models as a worker sees them under pytest-xdist: each one loaded (from the cache) when a
    test first asks for it, once the controller's build of it says done (a marker file per
    model), so a test waits for its own model only, not for all of them."""

    def __init__(self, markers):
        self._markers, self._models = markers, {}

    def __getitem__(self, name):
        if name not in self._models:
            if name not in _factories():
                raise KeyError(name)
            if self._markers is not None:
                import time

                while not (self._markers / name).exists() and not (self._markers / "failed").exists():
                    time.sleep(0.2)
            # a cache hit (or the build, raising its error); a batch part loads when first batched
            self._models[name] = _factories()[name](quiet=True)
        return self._models[name]

    def __iter__(self):
        return iter(_factories())

    def __len__(self):
        return len(_factories())


def pytest_sessionstart(session):
    """Under pytest-xdist, for the whole suite, the controller builds the models in the
    background while the workers run the tests, with its build progress on the terminal (a
    worker's output is not shown); a worker's test that needs a model waits until the controller
    says that model is done (a marker file per model, in the folder pytest_configure_node names),
    then loads it from the cache."""
    config = session.config
    if hasattr(config, "workerinput") or getattr(config.option, "numprocesses", None) in (None, 0):
        return
    source = getattr(config, "args_source", None)
    if source is None or source != pytest.Config.ArgsSource.TESTPATHS:
        return  # only for the whole suite: a run of chosen tests builds what its tests need
    import tempfile
    import threading
    from pathlib import Path

    capture = config.pluginmanager.getplugin("capturemanager")
    markers = Path(tempfile.mkdtemp(prefix="pi_robust_builds_"))
    config._pi_robust_markers = markers

    def build():
        with capture.global_and_fixture_disabled():  # the controller runs no test itself
            try:
                _build_all(quiet=False, ready=lambda name: (markers / name).write_text("done"))
            except Exception as exc:  # the workers' fixture builds again and raises it there
                print(f"conftest: building the models failed: {exc}", file=sys.stderr, flush=True)
                (markers / "failed").write_text(str(exc))

    config._pi_robust_builds = threading.Thread(target=build, name="pi_robust model builds", daemon=True)
    config._pi_robust_builds.start()


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """(pytest-xdist, controller) Tells each worker where the controller's builds say done."""
    markers = getattr(node.config, "_pi_robust_markers", None)
    if markers is not None:
        node.workerinput["pi_robust_builds"] = str(markers)


def pytest_sessionfinish(session):
    """The controller's builds end before the session does (no compiler left running)."""
    builds = getattr(session.config, "_pi_robust_builds", None)
    if builds is not None:
        import shutil

        builds.join()
        shutil.rmtree(session.config._pi_robust_markers, ignore_errors=True)


@pytest.fixture(scope="session")
def compiled(pytestconfig):
    """The example systems compiled once per session (in parallel; cached across sessions under
    $PI_ROBUST_CACHE_DIR or ~/.cache/pi_robust). In a run without workers a build's progress
    reaches the terminal (the capture is suspended while they run), so a cold cache does not
    look like a hang; under pytest-xdist the controller builds and shows it
    (pytest_sessionstart) and the workers wait for it."""
    worker = getattr(pytestconfig, "workerinput", None)
    if worker is not None:
        from pathlib import Path

        markers = worker.get("pi_robust_builds")
        return _WhenBuilt(Path(markers) if markers else None)
    capture = pytestconfig.pluginmanager.getplugin("capturemanager")
    with capture.global_and_fixture_disabled():
        return _build_all(quiet=False)
