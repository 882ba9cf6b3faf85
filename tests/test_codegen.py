"""pi_robust.codegen: how a generated model is built (issue 26): in parts, each observer kind's
batch only when a batch of that kind first runs; under a lock that a second process waits on; keyed by the headers each part
includes; with clear errors for a cache that cannot be written."""

import subprocess
from pathlib import Path
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import codegen, systems
from pi_robust.batch import Scenario, simulate_batch


def test_the_batch_is_its_own_part_and_takes_the_loops_types(compiled, monkeypatch):
    """simulate_batch comes from the batch library of the controllers' observer kind, a library
    of its own, loaded after the loops library; it accepts the models and controllers the loops
    library made, gives what the runs alone give, and refuses controllers of the other kind."""
    plant = compiled["dc_motor"]  # a BATCHED model: its PI batch part is built by the fixture
    facade = plant._core_module
    batch = facade.batch_module("pi")
    assert isinstance(batch, pr._core.BatchLibrary) and isinstance(facade._library, pr._core.ModelLibrary)
    assert "batch_luenberger" not in facade._batches  # no batch of that kind ran: not built
    op = plant.operating_point
    classical = pr.IoLinearizingController(plant, [(-20.0,) * r for r in plant.system.relative_degree],
                                           observer="luenberger", observer_bandwidth=150.0,
                                           reference=tuple(plant.output(op))).to_core()  # its loops part
    assert plant.prepare_controllers("luenberger") is plant and list(plant._core_controllers) == ["pi", "luenberger"]
    with pytest.raises(ValueError, match=r"observer must be one of \['pi', 'luenberger'\], got 'kalman'"):
        plant.prepare_controllers("kalman")
    monkeypatch.setattr(facade._build, "module", None)  # looked up once: no second build or hash
    assert facade.batch_module("pi") is batch and facade.batch_module() is batch
    with pytest.raises(ValueError, match=r"observer must be one of \['pi', 'luenberger'\], got 'kalman'"):
        facade.batch_module("kalman")
    ctrl = pr.IoLinearizingController(plant, [(-20.0,) * r for r in plant.system.relative_degree],
                                      observer_bandwidth=150.0, reference=tuple(plant.output(op)))
    out = simulate_batch([Scenario(plant, ctrl)], t_final=0.05, dt=1e-4, settling_time=0.0, record_every=1,
                         progress=False)
    alone = pr.simulate(plant, ctrl, t_final=0.05, dt=1e-4)
    np.testing.assert_array_equal(out.results[0].x, alone.x)
    # the PI part runs the PI kind alone: a Luenberger controller is refused (by the library's own
    # C++ code, its exception reaching Python as a ValueError)
    z0 = classical.initial_observer_state(plant.measure(op))
    with pytest.raises(ValueError, match="this batch library runs the 'pi' observer kind, got 'luenberger'"):
        pr._core.simulate_batch_with(batch, [plant._core], [classical], [[]], [[]], [op], [z0], [0], 0.01, 1e-4, 0.0)


def test_the_built_in_models_batch_is_a_library_built_when_first_needed(tmp_path, monkeypatch):
    """pip install compiles no batch: the built-in ThreeMassChain's batch of each observer kind is
    a library built into the model cache when first needed (codegen.builtin_batch), with all
    three lane widths, in two translation units (the first declares extern the 2- and 4-wide lane
    loops the second instantiates; two compilers at once, or one after the other with one). It
    gives what the runs alone give, bit for bit, at every width, and is loaded once."""
    with pytest.raises(ValueError, match=r"observer must be one of \['pi', 'luenberger'\], got 'kalman'"):
        codegen.builtin_batch("kalman")
    with pytest.raises(ValueError, match="jobs must be an integer >= 1, got 0"):
        codegen.builtin_batch("pi", jobs=0)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(codegen.CompilationError, match=r"cannot create the model cache .*PI_ROBUST_CACHE_DIR"):
        codegen.builtin_batch("pi", cache_dir=blocker / "cache")
    model = "pi_robust::ThreeMassChain"
    for part, kind in (("batch_pi", "PiObservers"), ("batch_luenberger", "LuenbergerObservers")):
        first, second = codegen._builtin_batch_sources(part)
        assert "#include <pi_robust/models/three_mass_chain.hpp>" in first and "pybind11" not in first
        assert f"run_batch<Model, pi_robust::{kind}>" in first and "pi_robust_batch_library()" in first
        assert f"PI_ROBUST_ERASED_EXTERN_NARROW_LANES({model}, pi_robust::{kind})" in first
        assert "PI_ROBUST_LANE_WIDTH" not in first + second and "NARROW_LANES_UNIT" not in first
        assert f"PI_ROBUST_ERASED_NARROW_LANES_UNIT({model}, pi_robust::{kind})" in second
        assert "pi_robust_batch_library" not in second and "run_batch" not in second
    text = (codegen._own_headers()[1] / "erased_batch.hpp").read_text()
    extern, unit = (text[text.index(f"#define PI_ROBUST_ERASED_{m}(M, Obs)"):].split("\n#define")[0].split("\n\n")[0]
                    .replace("\\", " ") for m in ("EXTERN_NARROW_LANES", "NARROW_LANES_UNIT"))
    assert extern.count("extern template") == 2 and " ".join(extern.replace("extern template", "template").split()[2:]) \
        == " ".join(unit.split()[2:])
    runs = [Scenario(pr.ThreeMassChain(m=m), pr.paper_controller("pi"), disturbance=[pr.Constant(1.0)] * 3)
            for m in np.linspace(0.45, 0.55, 9)]
    alone = [pr.simulate(r.plant, r.controller, t_final=0.05, dt=1e-4, record_every=10, disturbance=r.disturbance)
             for r in runs]
    settings = dict(t_final=0.05, dt=1e-4, settling_time=0.0, progress=False)
    kept = simulate_batch(runs, lanes=1, record_every=10, **settings)  # trajectories kept: every run alone
    for got, expected in zip(kept.results, alone):
        np.testing.assert_array_equal(got.x, expected.x)
        np.testing.assert_array_equal(got.u, expected.u)
    columns = [c for c in kept.table if c.startswith(("max_abs_", "rms_", "final_"))]
    for lanes in (2, 4, 8):  # metrics only: the runs in lanes (9 runs: groups of `lanes`, the last alone)
        out = simulate_batch(runs, lanes=lanes, **settings)
        assert out.info["lanes"] == lanes and max(out.info["lane_width"]) == lanes
        for column in columns:
            np.testing.assert_array_equal(out.table[column], kept.table[column])
    library = codegen.builtin_batch("pi")
    monkeypatch.setattr(codegen, "_header_digest", None)  # loaded once: no second build or hash
    assert codegen.builtin_batch("pi") is library and isinstance(library, pr._core.BatchLibrary)


def test_a_library_s_units_run_jobs_at_a_time_and_a_failure_names_its_unit(tmp_path, monkeypatch):
    """_compile_library runs its units `jobs` at a time (all at once by default); a unit that
    fails is named by its own source, kept beside the cache, and nothing is left as the target."""
    batches = []

    def run_all(commands, compiler):
        batches.append([c[-3] for c in commands])  # each command: ... source -o output
        return (0, "unit.cpp:1: error: the second unit failed") if len(batches) == 2 else None

    monkeypatch.setattr(codegen, "_run_all", run_all)
    target = tmp_path / "lib.so"
    with pytest.raises(codegen.CompilationError, match=r"the library \(test\) did not compile \(source kept at "
                                                        r".*lib\.failed\.cpp\); compiler said:\n.*second unit failed"):
        codegen._compile_library(target, "lib", ["first", "second"], ["// one", "// two"], ["-O0", "-shared"],
                                 cxx=["c++"], includes=codegen.include_dirs(), what="test", failure="the library (test)",
                                 verbose=False, quiet=True, jobs=1)
    assert [[Path(b).name for b in batch] for batch in batches] == [["lib_first.cpp"], ["lib_second.cpp"]]
    assert (tmp_path / "lib.failed.cpp").read_text() == "// two" and not target.exists()
    batches.clear()
    with pytest.raises(codegen.CompilationError):
        codegen._compile_library(target, "lib", ["first", "second"], ["// one", "// two"], ["-O0", "-shared"],
                                 cxx=["c++"], includes=codegen.include_dirs(), what="test", failure="the library",
                                 verbose=False, quiet=True)
    assert [len(batch) for batch in batches] == [2, 1]  # both units at once, then the link (which "failed")


def test_the_built_in_models_two_batch_kinds_build_at_once():
    """One kind's build (its lock held) does not hold up the other kind's."""
    import threading

    got = []
    with codegen._BUILTIN_LOCKS["batch_pi"]:
        other = threading.Thread(target=lambda: got.append(codegen.builtin_batch("luenberger", quiet=True)))
        other.start()
        other.join(timeout=300)
    assert got and isinstance(got[0], pr._core.BatchLibrary)


def test_a_build_in_another_namespace_per_model_build():
    """The model's C++ types are unique per build (an inline namespace named by the key), so two
    builds of one system (other sensors) can both be loaded with global types."""
    system = systems.magnetic_levitation()
    header = codegen.generate_header(system)
    a = codegen._module_source(system, header, "m", "loops", tag="b1")
    b = codegen._module_source(system, header, "m", "loops", tag="b2")
    assert "inline namespace b1 {" in a and "inline namespace b2 {" in b
    assert a.replace("b1", "b2") == b
    assert "run_batch<Model, pi_robust::PiObservers>" in codegen._module_source(system, header, "m", "batch_pi",
                                                                               tag="b1")
    assert "pi_robust::LuenbergerObservers>" in codegen._module_source(system, header, "m", "batch_luenberger")
    assert codegen.PARTS == ("loops", "loops_deferred", "loops_luenberger", "batch_pi", "batch_luenberger")
    with pytest.raises(ValueError, match="part must be one of"):
        codegen._module_source(system, header, "m", "all")


def test_the_loops_parts_as_two_translation_units():
    """A loops part is a library of one observer kind: "loops" (the PI-observers, with the model
    and both closed loops; what a run with a fault monitor, step(), the open loop and design files
    need from its second library, "loops_deferred") and "loops_luenberger" (the classical kind,
    whole). With two compilers, two sources of each: the first holds the model, the controller's
    methods and the export, declaring the closed loops (continuous and sampled) extern; the second
    instantiates exactly those (the second library's: the monitor's and the design files')."""
    system = systems.magnetic_levitation()
    header = codegen.generate_header(system)
    model = "pi_robust::generated::MagneticLevitation"
    for part, kind in (("loops", "PiObservers"), ("loops_luenberger", "LuenbergerObservers")):
        whole, first, second = (codegen._module_source(system, header, "m", part, unit=u)
                                for u in ("whole", "first", "second"))
        for source in (whole, first, second):
            assert "pybind11" not in source and "Python.h" not in source
        assert "pi_robust_model_library()" in whole and "pi_robust_model_library()" in first
        assert f"LibraryOf<Model, pi_robust::{kind}>::make" in whole
        assert "PI_ROBUST_ERASED_EXTERN_LOOPS" not in whole and "LOOPS_UNIT" not in whole
        assert f"PI_ROBUST_ERASED_EXTERN_LOOPS({model}, pi_robust::{kind})" in first
        assert "pi_robust_model_library" not in second
        assert f"PI_ROBUST_ERASED_LOOPS_UNIT({model}, pi_robust::{kind})" in second
    loops, luenberger, deferred = (codegen._module_source(system, header, "m", p)
                                   for p in ("loops", "loops_luenberger", "loops_deferred"))
    # where each library finds its deferred operations: the PI library in its second library, which
    # it is given a way to load; the Luenberger library in itself
    assert f"PI_ROBUST_ERASED_DEFERRED_LOADED({model}, pi_robust::PiObservers)" in loops
    assert "make(\"MagneticLevitation\", Model::NP, &make_model, &pi_robust::erased::set_deferred_provider)" in loops
    assert f"PI_ROBUST_ERASED_DEFERRED_HERE({model}, pi_robust::LuenbergerObservers)" in luenberger
    assert f"PI_ROBUST_ERASED_DEFERRED_MODEL_HERE({model})" in luenberger and "set_deferred_provider" not in luenberger
    assert "pi_robust_deferred_library()" in deferred and "LibraryOf" not in deferred and "LOOPS" not in deferred
    # the second library in two units too: the export, step() and the open loop; then the monitor's
    # setting, view and residuals and the design files, declared extern in the first
    d_first, d_second = (codegen._module_source(system, header, "m", "loops_deferred", unit=u)
                         for u in ("first", "second"))
    assert "pi_robust_deferred_library()" in d_first and "pi_robust_deferred_library" not in d_second
    assert f"PI_ROBUST_ERASED_EXTERN_DEFERRED({model}, pi_robust::PiObservers)" in d_first
    assert f"PI_ROBUST_ERASED_DEFERRED_UNIT({model}, pi_robust::PiObservers)" in d_second
    assert "EXTERN_DEFERRED" not in deferred and "DEFERRED_UNIT" not in deferred
    with pytest.raises(ValueError, match="unit must be 'whole', or 'first'/'second' for loops or loops_deferred or "
                                         "loops_luenberger"):
        codegen._module_source(system, header, "m", "batch_pi", unit="first")
    # what the first unit declares extern is what the second instantiates: one signature
    own, bindings = codegen._own_headers()
    text = (bindings / "erased.hpp").read_text()

    def signatures(macro):
        return " ".join(macro.replace("\\", " ").replace("extern template", "template").split()[3:])

    extern = text[text.index("#define PI_ROBUST_ERASED_EXTERN_LOOPS(M, Obs)"):]
    extern = extern[:extern.index("#define", 10)]
    unit = text[text.index("#define PI_ROBUST_ERASED_LOOPS_UNIT(M, Obs)"):].split("\n\n")[0]
    assert extern.count("extern template") == 2 and signatures(extern) == signatures(unit)
    extern, unit = (text[text.index(f"#define PI_ROBUST_ERASED_{m}(M, Obs)"):].split("\n")[0]
                    for m in ("EXTERN_DEFERRED", "DEFERRED_UNIT"))
    assert extern.count("extern template") == 1 and signatures(extern) == signatures(unit)


def test_the_first_build_leaves_the_rest_to_a_second_library_built_when_needed(tmp_path, monkeypatch):
    """compile() builds what simulate needs, continuous or sampled (issue 26: the first result
    sooner); step(), the fault monitor and the open loop come from the controller's second
    library, built when a controller to step is made (to_core(sample_time=...)) or one of them
    first runs. A second library that does not build is an error that says so, leaves no library
    behind, and the next call builds it."""
    import sympy as sp

    from pi_robust.symbolic import ControlAffineSystem

    x1, x2, u = sp.symbols("x1 x2 u")
    system = ControlAffineSystem(states=[x1, x2], inputs=[u], f=[x2, -sp.sin(x1) - x2], g=[[0], [1]], h=[x1],
                                 name="StagedPendulum")
    plant = system.compile(cache_dir=tmp_path, quiet=True)

    def second():
        return sorted(tmp_path.glob("*_loops_deferred_*.so"))

    ctrl = pr.IoLinearizingController(plant, [(-20.0, -20.0)], observer_bandwidth=200.0, reference=(0.1,))
    continuous = pr.simulate(plant, ctrl, t_final=0.6, dt=1e-4)
    sampled = pr.simulate(plant, ctrl, t_final=0.6, dt=1e-4, sample_time=1e-4)
    assert abs(continuous.x[0, -1] - 0.1) < 1e-3 and abs(sampled.x[0, -1] - 0.1) < 1e-3  # both track
    # sampled every RK4 step: the continuous run's trajectory to within 1 % of its size
    assert np.max(np.abs(sampled.x - continuous.x)) < 0.01 * np.max(np.abs(continuous.x))
    assert second() == [] and len(list(tmp_path.glob("*.so"))) == 1
    real = codegen._module_source

    def broken(system, header, module_name, part="loops", **kw):
        source = real(system, header, module_name, part, **kw)
        return source + "\n#error not this time\n" if part == "loops_deferred" else source

    monkeypatch.setattr(codegen, "_module_source", broken)
    with pytest.raises(RuntimeError, match=r"second library .* is not available: .*did not compile"):
        ctrl.to_core(sample_time=1e-4)
    assert second() == [] and [p.name for p in tmp_path.iterdir() if p.is_dir()] == []
    monkeypatch.setattr(codegen, "_module_source", real)
    core = ctrl.to_core(sample_time=1e-4)  # a controller to step: its second library now, not at the first step
    assert len(second()) == 1
    assert np.all(np.isfinite(core.step(plant.measure(plant.operating_point))))
    assert core.monitor["enabled"] is False
    t, x = pr.simulate_open_loop(plant, t_final=0.01, dt=1e-4)
    assert x.shape == (2, 101)


def test_build_jobs_from_the_environment_or_the_argument(monkeypatch):
    monkeypatch.delenv("PI_ROBUST_BUILD_JOBS", raising=False)
    monkeypatch.setattr(codegen.os, "cpu_count", lambda: 2)
    assert codegen.build_jobs() == 2
    monkeypatch.setattr(codegen.os, "cpu_count", lambda: 1)
    assert codegen.build_jobs() == 1
    monkeypatch.setenv("PI_ROBUST_BUILD_JOBS", "3")
    assert codegen.build_jobs() == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("PI_ROBUST_BUILD_JOBS", bad)
        with pytest.raises(ValueError, match=r"PI_ROBUST_BUILD_JOBS must be an integer >= 1"):
            codegen.build_jobs()
    with pytest.raises(ValueError, match=r"jobs must be an integer >= 1, got 0"):
        systems.damped_two_mass().compile(jobs=0)


def test_the_optimization_of_each_part_from_the_environment(monkeypatch):
    """Users' builds: the loops part at -O2, the batch parts at -O3; $PI_ROBUST_OPTIMIZATION sets
    every part's, is in the cache key of each (another level, another file), and a value that is
    no optimization flag is refused naming it."""
    monkeypatch.delenv("PI_ROBUST_OPTIMIZATION", raising=False)
    assert codegen.optimization("loops") == "-O2" and codegen.optimization("batch_pi") == "-O3"
    assert "-O2" in codegen._part_flags("loops") and "-O3" in codegen._part_flags("batch_luenberger")
    system = systems.damped_two_mass()
    header = codegen.generate_header(system)
    default = codegen._Build(system, header, codegen.cache_dir(), verbose=False, quiet=True).key
    monkeypatch.setenv("PI_ROBUST_OPTIMIZATION", " -O1 ")
    assert codegen.optimization("loops") == codegen.optimization("batch_pi") == "-O1"
    assert "-O1" in codegen._part_flags("batch_pi") and "-O3" not in codegen._part_flags("batch_pi")
    assert codegen._Build(system, header, codegen.cache_dir(), verbose=False, quiet=True).key != default
    for bad in ("-O4", "fast", "-Ofast"):
        monkeypatch.setenv("PI_ROBUST_OPTIMIZATION", bad)
        with pytest.raises(ValueError, match=r"PI_ROBUST_OPTIMIZATION must be one of -O0, -O1, -O2, -O3, -Os, -Og"):
            codegen.optimization()
    with pytest.raises(ValueError, match="part must be one of"):
        codegen.optimization("lanes")


def _gxx_with_the_installed_precompiled_header():
    """The compiler, where the package came with a precompiled header: g++ (others have none) and
    a `pip install` (an editable install runs from the source tree, which holds none); else skip."""
    cxx = codegen._compiler()
    if "Free Software Foundation" not in subprocess.run(cxx + ["--version"], capture_output=True, text=True).stdout:
        pytest.skip(f"the precompiled header is g++'s; the compiler here is {cxx}")
    if not (Path(codegen.__file__).parent / "include").is_dir():
        pytest.skip(f"an editable install (pi_robust runs from {Path(codegen.__file__).parent}) has no precompiled header")
    return cxx


def test_the_precompiled_binding_templates_serve_a_users_loops_parts(tmp_path, monkeypatch):
    """`pip install` precompiles erased.hpp (CMakeLists.txt) with the loops parts' default flags:
    codegen shows it to the compiler for those flags, and g++ uses it (its -H line marks a
    precompiled header it used with "!"; -Winvalid-pch would say why not). Not shown for the test
    session's -O1 nor for a batch part's flags: g++ refuses a precompiled header of other macros,
    and one of another optimization level compiles the headers' functions at its own."""
    monkeypatch.delenv("PI_ROBUST_OPTIMIZATION", raising=False)
    cxx = _gxx_with_the_installed_precompiled_header()
    flags = codegen._part_flags("loops")
    shown = codegen._precompiled(flags)
    assert shown == [f"-I{codegen._PRECOMPILED}"]
    (tmp_path / "unit.cpp").write_text('// a generated unit starts so\n#include "erased.hpp"\n')
    includes = [f"-I{d}" for d in (*codegen.include_dirs()[:2], codegen.eigen_include())]
    run = subprocess.run(cxx + [f for f in flags if f != "-shared"] + ["-Winvalid-pch", "-H", "-fsyntax-only"]
                         + shown + includes + [str(tmp_path / "unit.cpp")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"! {codegen._PRECOMPILED / 'erased.hpp.gch'}" in run.stderr.splitlines()
    assert "not used because" not in run.stderr
    assert codegen._precompiled([*codegen._part_flags("batch_pi"), *codegen._lane_flags()]) == []
    monkeypatch.setenv("PI_ROBUST_OPTIMIZATION", "-O1")
    assert codegen._precompiled(codegen._part_flags("loops")) == []


def test_a_precompiled_header_of_other_headers_is_not_shown(tmp_path, monkeypatch):
    """g++ does not check that a precompiled header was built from the headers it stands for:
    codegen does, against its manifest's SHA-256 of each (a header copied over an install, an
    editable tree) and Eigen's Macros.h (which holds its version): one header changed, one missing
    from the manifest, another Eigen, other flags, or no manifest, and the precompiled header is not
    shown."""
    import hashlib
    import shutil

    own, bindings = codegen._own_headers()
    inc = tmp_path / "include"
    shutil.copytree(own / "pi_robust", inc / "pi_robust")
    shutil.copytree(bindings, inc / "bindings")
    monkeypatch.setattr(codegen, "_own_headers", lambda: (inc, inc / "bindings"))
    closure = codegen._header_closure(inc, inc / "bindings", '#include "erased.hpp"')
    assert {"bindings/erased.hpp", "pi_robust/io_linearizing_controller.hpp"} <= {name for name, _ in closure}
    folder = tmp_path / "pch"
    folder.mkdir()
    (folder / "erased.hpp.gch").write_bytes(b"")
    headers = [f"header {name} {hashlib.sha256(path.read_bytes()).hexdigest()}" for name, path in closure]
    macros = codegen.eigen_include() / "Eigen" / "src" / "Core" / "util" / "Macros.h"
    eigen = f"eigen {hashlib.sha256(macros.read_bytes()).hexdigest()}"
    manifest = folder / "manifest.txt"
    manifest.write_text("\n".join(["# test", "compiler GNU 0 c++", "flags -O2 -std=c++17 -DX=\"gen\"", eigen,
                                   *headers]))
    flags = ["-O2", "-std=c++17", "-shared", "-DX=\"gen\""]
    assert codegen._precompiled(flags, folder) == [f"-I{folder}"]
    assert codegen._precompiled(["-O1", "-std=c++17", "-shared", "-DX=\"gen\""], folder) == []
    manifest.write_text("\n".join(["flags -O2 -std=c++17 -DX=\"gen\"", eigen, *headers[1:]]))
    assert codegen._precompiled(flags, folder) == []
    manifest.write_text("\n".join(["flags -O2 -std=c++17 -DX=\"gen\"", "eigen " + "0" * 64, *headers]))
    assert codegen._precompiled(flags, folder) == []
    manifest.write_text("\n".join(["flags -O2 -std=c++17 -DX=\"gen\"", eigen, *headers]))
    changed = closure[-1][1]
    changed.write_text(changed.read_text() + "// changed\n")
    assert codegen._precompiled(flags, folder) == []
    manifest.unlink()
    assert codegen._precompiled(flags, folder) == []


def test_a_precompiled_header_gxx_cannot_read_falls_back_to_the_headers(tmp_path, monkeypatch):
    """A precompiled header g++ cannot read (here truncated) fails the compiler, not just the
    header's use: the build runs again without it, says so in a RuntimeWarning, and the library
    is built. An error of the source itself is the CompilationError, built once, with no warning."""
    monkeypatch.delenv("PI_ROBUST_OPTIMIZATION", raising=False)
    cxx = _gxx_with_the_installed_precompiled_header()
    bad = tmp_path / "pch"
    bad.mkdir()
    with open(codegen._PRECOMPILED / "erased.hpp.gch", "rb") as whole:
        (bad / "erased.hpp.gch").write_bytes(whole.read(1 << 20))
    monkeypatch.setattr(codegen, "_precompiled", lambda flags: [f"-I{bad}"])
    flags, includes = codegen._part_flags("loops"), codegen.include_dirs()
    source = ('#include "erased.hpp"\n'
              'extern "C" __attribute__((visibility("default"))) int pi_robust_probe() { return 7; }\n')
    target = tmp_path / "probe.so"
    with pytest.warns(RuntimeWarning, match=r"precompiled header in .*pch failed this build \(.*PCH"):
        codegen._compile_library(target, "probe", ["only"], [source], flags, cxx=cxx, includes=includes,
                                 what="a probe", failure="the probe", verbose=False, quiet=True, precompiled=True)
    import ctypes

    assert ctypes.CDLL(str(target)).pi_robust_probe() == 7
    monkeypatch.setattr(codegen, "_precompiled", lambda flags: [f"-I{codegen._PRECOMPILED}"])
    broken = tmp_path / "broken.so"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(codegen.CompilationError, match="the probe did not compile"):
            codegen._compile_library(broken, "broken", ["only"], [source.replace("return 7;", "return seven;")],
                                     flags, cxx=cxx, includes=includes, what="a probe", failure="the probe",
                                     verbose=False, quiet=True, precompiled=True)
    assert not broken.exists()


def test_a_cache_that_cannot_be_created_is_a_clear_error(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(codegen.CompilationError, match=r"cannot create the model cache .*PI_ROBUST_CACHE_DIR"):
        systems.damped_two_mass(k=23.0).compile(cache_dir=blocker / "cache")


def test_a_second_process_waits_for_the_lock(tmp_path):
    """_CacheLock excludes: a process that holds it for 1.5 s keeps this one out for that long,
    so the two never build the same part at once (the holder writes when it starts and ends)."""
    lock = tmp_path / "part.so.lock"
    log = tmp_path / "log"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time, pathlib
        from pi_robust.codegen import _CacheLock
        with _CacheLock(pathlib.Path({str(lock)!r})):
            pathlib.Path({str(log)!r}).write_text(repr(time.time()))
            time.sleep(1.5)
            pathlib.Path({str(log)!r}).write_text(pathlib.Path({str(log)!r}).read_text() + " " + repr(time.time()))
        """)])
    try:
        deadline = time.time() + 60
        while not log.exists() and time.time() < deadline:  # the holder has the lock
            time.sleep(0.01)
        with codegen._CacheLock(lock):
            entered = time.time()
    finally:
        holder.wait(timeout=60)
    start, end = map(float, log.read_text().split())
    assert entered >= end > start


def test_progress_is_reported_unless_quiet(capsys, monkeypatch):
    monkeypatch.setattr(codegen._Progress, "every", 0.05)
    with codegen._Progress("compiling model 'X': loops", quiet=False, where="cache"):
        time.sleep(0.2)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "pi_robust: compiling model 'X': loops (once: cached in cache) ..."
    assert any(line.endswith("s so far") for line in err[1:-1])
    assert err[-1].startswith("pi_robust: compiling model 'X': loops: done in ")
    with codegen._Progress("quiet", quiet=True, where="cache"):
        time.sleep(0.1)
    assert capsys.readouterr().err == ""


def test_a_header_change_rebuilds_only_the_parts_that_include_it(tmp_path):
    """A part's cache key holds the digest of the package headers it includes (followed through
    their #include lines): editing the lane loops changes the batch's key, not the loops'; editing
    the signals (which both include) changes both; a header no part includes changes neither."""
    import shutil

    own, bindings = codegen._own_headers()
    own_copy, bindings_copy = tmp_path / "include", tmp_path / "bindings"
    shutil.copytree(own, own_copy, ignore=shutil.ignore_patterns("pi_robust_bindings"))
    shutil.copytree(bindings, bindings_copy)
    system = systems.magnetic_levitation()
    header = codegen.generate_header(system)
    sources = {part: codegen._module_source(system, header, "m", part) for part in codegen.PARTS}

    def digests():
        return {part: codegen._header_digest(own_copy, bindings_copy, src) for part, src in sources.items()}

    names = {part: [n for n, _ in codegen._header_closure(own_copy, bindings_copy, src)] for part, src in sources.items()}
    assert "pi_robust/lane_loops.hpp" not in names["loops"] and "pi_robust/lane_loops.hpp" in names["batch_pi"]
    assert "pi_robust/signals.hpp" in names["loops"] and "bindings/erased_batch.hpp" in names["batch_pi"]
    assert names["batch_pi"] == names["batch_luenberger"]
    before = digests()
    (own_copy / "pi_robust" / "models" / "three_mass_chain.hpp").write_text("// edited\n")
    assert digests() == before
    with open(own_copy / "pi_robust" / "lane_loops.hpp", "a") as f:
        f.write("// edited\n")
    after = digests()
    assert after["loops"] == before["loops"] and after["batch_pi"] != before["batch_pi"]
    with open(own_copy / "pi_robust" / "signals.hpp", "a") as f:
        f.write("// edited\n")
    last = digests()
    assert last["loops"] != after["loops"] and last["batch_pi"] != after["batch_pi"]


def test_the_disturbance_estimate_is_solved_by_loops_where_the_rank_allows(monkeypatch):
    """Eigen's complete orthogonal decomposition costs about 7 s of compile time per unit, so
    generated code solves eta = M E d by pi_robust::least_squares (full column rank),
    min_norm_solve (fewer rows, full row rank) or as zero (M E = 0), after taking out rows and
    columns that are identically zero, and keeps the decomposition only where the rank, checked at
    random points, is deficient even then."""
    import sympy as sp

    a, b, x = sp.symbols("a b x")
    assert codegen._solve_kind(sp.Matrix([[0, 0], [0, 0]])) == ("zero", [], [])
    assert codegen._solve_kind(sp.Matrix([[1, a], [x, 2], [0, b]])) == ("least_squares", [0, 1, 2], [0, 1])
    assert codegen._solve_kind(sp.Matrix([[1, a, 0], [x, 2, b]])) == ("min_norm", [0, 1], [0, 1, 2])
    assert codegen._solve_kind(sp.Matrix([[x, 2 * x], [a, 2 * a]]))[0] == "decomposition"  # rank 1
    # zero rows and columns out first: [[1], [2]] (rank 1, least squares)
    assert codegen._solve_kind(sp.Matrix([[1, 0, 0], [2, 0, 0]])) == ("least_squares", [0, 1], [0])
    assert codegen._solve_kind(sp.Matrix([[1, 0, x], [0, 0, 0], [2, 0, 2 * x]]))[0] == "decomposition"
    # an entry zero only after simplification is zero: [[1, 0], [2, 0]] once sin^2 + cos^2 - 1 is
    assert codegen._solve_kind(sp.Matrix([[1, sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1], [2, 0]])) == \
        ("least_squares", [0, 1], [0])
    # an entry off zero at the random point needs no simplify; one near zero there still gets it
    from pi_robust.symbolic import identically_zero

    calls = []
    real_simplify = sp.simplify
    monkeypatch.setattr(sp, "simplify", lambda e: calls.append(e) or real_simplify(e))
    assert not identically_zero(a * sp.exp(x) - b) and calls == []
    assert not identically_zero(1e-30 * a) and len(calls) == 1
    assert identically_zero(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1) and len(calls) == 2
    assert not identically_zero(1 / (x - 1) - 1 / (x - 1) + sp.sqrt(-a)) and len(calls) == 2
    general = codegen.generate_header(systems.field_controlled_dc_motor())
    assert "d = least_squares<NY, ND>(ME, eta);" in general and "completeOrthogonal" not in general
    zero = codegen.generate_header(systems.magnetic_levitation())
    assert "d = Eigen::Matrix<double, ND, 1>::Zero();" in zero and "completeOrthogonal" not in zero
    # the quadrotor's M E (4 x 5, rank 2): its three zero columns taken out, a 4 x 2 least squares
    quadrotor = codegen.generate_header(systems.quadrotor().dynamic_extension().system)
    assert "least_squares<4, 2>(A, e);" in quadrotor and "completeOrthogonal" not in quadrotor
    assert "d.setZero();\n      d(3) = solved(0);\n      d(4) = solved(1);" in quadrotor
    mechanical = codegen.generate_header(systems.three_mass_chain())
    assert "least_squares<NY + NE, NQ>(M, eta)" in mechanical and "least_squares<NQ, ND>(Ea_" in mechanical
    assert "completeOrthogonal" not in mechanical and "colPivHouseholderQr" not in mechanical


def test_the_small_solves_at_the_batch_parts_own_flags(tmp_path, monkeypatch):
    """least_squares and min_norm_solve (pi_robust/least_squares.hpp) compiled with the flags of a
    generated model's batch part at their default optimization (-O3, NDEBUG: the test session
    builds its models at -O1), against numpy on random systems of every shape a generated model
    solves. g++ 12.2 once miscompiled the 1 x 1 least squares there (the right-hand side's
    reflection dropped: -b / a), which flipped a DC motor's d^ between simulate and
    simulate_batch."""
    monkeypatch.delenv("PI_ROBUST_OPTIMIZATION", raising=False)
    flags = [f for f in codegen._part_flags("batch_pi") if f not in ("-shared", "-fPIC")]
    assert "-O3" in flags and "-DNDEBUG" in flags
    rng = np.random.default_rng(11)
    lines, expected = [], []
    shapes = [("least_squares", r, c) for r, c in ((1, 1), (2, 1), (2, 2), (3, 1), (3, 2), (3, 3), (4, 2))]
    shapes += [("min_norm_solve", r, c) for r, c in ((1, 2), (1, 3), (2, 3), (2, 5))]
    for n, (fn, r, c) in enumerate(shapes):
        for trial in range(3):
            a, b = rng.normal(size=(r, c)) * 10.0 ** rng.uniform(-2, 2), rng.normal(size=r) * 100.0
            if trial == 0 and r == c == 1:
                a = np.array([[-25.0]])  # the DC motor's M E, negative
            values = ", ".join(repr(float(v)) for v in a.ravel())
            rhs = ", ".join(repr(float(v)) for v in b)
            # (the comma initializer fills row by row)
            lines.append(f"  {{ Eigen::Matrix<double, {r}, {c}> m; m << {values};\n"
                         f"    Eigen::Matrix<double, {r}, 1> b; b << {rhs};\n"
                         f"    const auto x = pi_robust::{fn}<{r}, {c}>(m, b);\n"
                         f"    for (int i = 0; i < {c}; ++i) std::printf(\"%.17g\\n\", x(i)); }}")
            expected.append(np.linalg.lstsq(a, b, rcond=None)[0])
    source = ("#include <pi_robust/least_squares.hpp>\n#include <cstdio>\nint main() {\n" + "\n".join(lines)
              + "\n}\n")
    (tmp_path / "solve.cpp").write_text(source)
    exe = tmp_path / "solve"
    includes = [f"-I{d}" for d in codegen.include_dirs()]
    subprocess.run(codegen._compiler() + flags + includes + [str(tmp_path / "solve.cpp"), "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    got = np.array([float(v) for v in subprocess.run([str(exe)], check=True, capture_output=True,
                                                     text=True).stdout.split()])
    np.testing.assert_allclose(got, np.concatenate(expected), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ["quadrotor", "unicycle", "dc_motor", "magnetic_levitation", "quadruple_tank"])
def test_the_generated_disturbance_solve_is_numpy_s_minimum_norm_least_squares(compiled, name):
    """The generated code's solve of eta = M(x) E d (the zero rows and columns of M E taken out,
    then least squares, the minimum-norm solve, or zero) against numpy's minimum-norm
    least-squares solution (np.linalg.lstsq, an SVD) of the whole M E, built from the sympy
    model, at random states near the operating point and random eta: the quadrotor's 4 x 5 M E
    with three zero columns (its reduced 4 x 2 least squares), the magnetic levitation's zero M E
    (d^ = 0), and three full ones."""
    import sympy as sp

    plant = compiled[name]
    system = plant.system
    rng = np.random.default_rng(7)
    E = np.array(system.E.subs(system.params).evalf(), dtype=float)
    # M(x): row i is d(L_f^(r_i - 1) h_i)/dx (section 4.2), differentiated by sympy here, not
    # simplified (ControlAffineSystem.disturbance_map simplifies it too: 23 s for the quadrotor)
    states = sp.Matrix(system.states)
    m_of_x = system.lambdify(sp.Matrix([list(sp.Matrix([system.output_chain(i)[r - 1]]).jacobian(states))
                                        for i, r in enumerate(system.relative_degree)]))
    op = np.array(plant.operating_point, dtype=float)
    for _ in range(5):
        x = op + rng.normal(scale=0.05, size=op.size) * np.maximum(1.0, np.abs(op))
        ME = np.array(m_of_x(x), dtype=float).reshape(-1, system.n_states) @ E
        eta = rng.normal(size=ME.shape[0])
        expected = np.linalg.lstsq(ME, eta, rcond=None)[0]
        got = plant.disturbance_estimate(x, eta)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(expected).max()))
        if name == "quadrotor":
            assert np.count_nonzero(np.abs(ME).max(axis=0) == 0.0) == 3 and np.all(got[:3] == 0.0)
        if name == "magnetic_levitation":
            assert np.all(ME == 0.0) and np.all(got == 0.0)
