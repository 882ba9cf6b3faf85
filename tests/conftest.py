import os
import sys
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import matplotlib
import pytest

matplotlib.use("Agg")

# One compiler per model build: the session builds two models at a time, one per core (a build
# that ran two compilers, one per translation unit, would only add CPU time here).
os.environ.setdefault("PI_ROBUST_BUILD_JOBS", "1")
# The session's generated models at -O1 (users' builds: loops -O2, batch parts -O3): the same
# arithmetic (no fast math, no contraction) at 17-21 % less compile time (pi_robust.codegen.optimization);
# the C++ tests (tests/cpp) compile the headers at -O2 as users do.
os.environ.setdefault("PI_ROBUST_OPTIMIZATION", "-O1")


#: The compiled models whose tests batch them, and the observer kinds they batch (test_lanes; the
#: extended systems' case of test_example_scripts_extended): their batch parts are built with the
#: rest, on both cores, instead of one at a time when a test first batches (the quadrotor's two
#: took 47 s at the end of a cold run, on one core, while the other had nothing left to do).
#: The longest first.
BATCHED = {"quadrotor": ("pi", "luenberger"), "unicycle": ("pi", "luenberger"), "dc_motor": ("pi",),
           "magnetic_levitation_newton": ("pi",), "piecewise_spring": ("pi",)}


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

    return {
        # the longest build first (66 s here): the pool's last round is then a short one
        "quadrotor": lambda **kw: systems.quadrotor().dynamic_extension().system.compile(
            measured_states=["T", "T_d1"], **kw),
        "three_mass_chain": lambda **kw: systems.three_mass_chain().compile(**kw),
        "flexible_joint_arm": lambda **kw: systems.flexible_joint_arm().compile(**kw),
        "two_link_manipulator": lambda **kw: systems.two_link_manipulator().compile(**kw),
        "damped_two_mass": lambda **kw: systems.damped_two_mass().compile(**kw),
        # the general class of eq. 1
        # as a user's build is by default: two translation units at once (its tests exercise both)
        "magnetic_levitation": lambda **kw: systems.magnetic_levitation().compile(jobs=2, **kw),
        "magnetic_levitation_newton": newton_maglev,
        "quadruple_tank": lambda **kw: systems.quadruple_tank().compile(**kw),
        "dc_motor": lambda **kw: systems.field_controlled_dc_motor().compile(**kw),
        "dc_motor_measured": lambda **kw: systems.field_controlled_dc_motor().compile(measured_states=["i_a"], **kw),
        "three_mass_chain_general": lambda **kw: systems.three_mass_chain().compile(
            structure="general", measured_states=["x2"], **kw),
        "piecewise_spring": lambda **kw: piecewise_spring().compile(**kw),
        # (a short build, last) examples/unicycle.py's system (in motion at 0.5 m/s: at rest the extension is singular)
        "unicycle": lambda **kw: systems.unicycle().dynamic_extension(operating_point={"v": 0.5}).system.compile(
            measured_states=["v"], **kw),
    }


def _build_all(quiet: bool, announce=None) -> dict:
    """Every model of _factories (then the built-in model's batch libraries and the batch parts of
    BATCHED, then the PI-observer libraries' second parts and the Luenberger parts of all), two
    builds at a time;
    `announce(name)` is called as each model's build ends (done or failed)."""
    with ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
        futures = {name: pool.submit(f, quiet=quiet) for name, f in _factories().items()}
        if announce is not None:
            for name, fut in futures.items():
                fut.add_done_callback(lambda _, name=name: announce(name))
        # the built-in model's batch libraries (pip install does not build them): most batch tests
        # batch its PI kind, test_batch and test_batch_dask its Luenberger kind too
        from pi_robust import codegen

        batches = [pool.submit(codegen.builtin_batch, kind, quiet=quiet) for kind in ("pi", "luenberger")]
        batches += [pool.submit(lambda fut=futures[name], kinds=kinds: fut.result().prepare_batch(kinds))
                    for name, kinds in BATCHED.items()]
        # then the PI-observer libraries' second parts and the Luenberger controllers' parts (built
        # when a test first needs one otherwise: a worker that needs one first builds it, and the
        # pool then finds it built)
        classical = [pool.submit(lambda fut=fut: fut.result().prepare_controllers(("pi", "luenberger")))
                     for fut in futures.values()]
        models = {name: fut.result() for name, fut in futures.items()}
        for fut in batches + classical:
            fut.result()
    return models


class _Models(Mapping):
    """(pytest-xdist worker) The session's models, each loaded when a test first asks for it,
    once the controller's build of it has ended (its marker file), so that a worker runs the
    tests of the models built first while the controller still builds the others. A model whose
    build failed there is built here, and its error raised in the test that asks."""

    def __init__(self, folder) -> None:
        self._folder, self._loaded = folder, {}
        self._names = list(_factories())

    def __getitem__(self, name):
        if name not in self._names:
            raise KeyError(name)
        if name not in self._loaded:
            import time

            while not ((self._folder / name).exists() or (self._folder / "done").exists()):
                time.sleep(0.2)
            self._loaded[name] = _factories()[name](quiet=True)
        return self._loaded[name]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def pytest_sessionstart(session):
    """Under pytest-xdist, for the whole suite, the controller builds the models in the
    background while the workers run the tests that need none, with its build progress on the
    terminal (a worker's output is not shown); a worker whose test needs a model waits until the
    controller's build of that model has ended (a marker file per model beside the one of
    pytest_configure_node), then loads it: the tests of the models built first run while the
    controller builds the rest."""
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
    marker = Path(tempfile.mkdtemp(prefix="pi_robust_builds_")) / "done"
    config._pi_robust_marker = marker

    def build():
        with capture.global_and_fixture_disabled():  # the controller runs no test itself
            try:
                _build_all(quiet=False, announce=lambda name: (marker.parent / name).write_text("built"))
            except Exception as exc:  # the workers' fixture builds again and raises it there
                print(f"conftest: building the models failed: {exc}", file=sys.stderr, flush=True)
            finally:
                marker.write_text("done")

    config._pi_robust_builds = threading.Thread(target=build, name="pi_robust model builds", daemon=True)
    config._pi_robust_builds.start()


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """(pytest-xdist, controller) Tells each worker where the controller's builds say done."""
    marker = getattr(node.config, "_pi_robust_marker", None)
    if marker is not None:
        node.workerinput["pi_robust_builds_done"] = str(marker)


def pytest_sessionfinish(session):
    """The controller's builds end before the session does (no compiler left running)."""
    builds = getattr(session.config, "_pi_robust_builds", None)
    if builds is not None:
        builds.join()
        marker = session.config._pi_robust_marker
        for path in marker.parent.iterdir():
            path.unlink()
        marker.parent.rmdir()


@pytest.fixture(scope="session")
def compiled(pytestconfig):
    """The example systems compiled once per session (in parallel; cached across sessions under
    $PI_ROBUST_CACHE_DIR or ~/.cache/pi_robust). In a run without workers a build's progress
    reaches the terminal (the capture is suspended while they run), so a cold cache does not
    look like a hang; under pytest-xdist the controller builds and shows it
    (pytest_sessionstart) and the workers wait for it."""
    worker = getattr(pytestconfig, "workerinput", None)
    if worker is not None:
        marker = worker.get("pi_robust_builds_done")
        if marker:
            from pathlib import Path

            return _Models(Path(marker).parent)
        return _build_all(quiet=True)
    capture = pytestconfig.pluginmanager.getplugin("capturemanager")
    with capture.global_and_fixture_disabled():
        return _build_all(quiet=False)
