"""Issue 23: the controller as dependency-free C99 (pi_robust.export_c), checked against the C++
step on the host (double to 1e-12, float32 within its measured bound) and, cross-compiled for a
Cortex-M4F with PyPI's ziglang, in the unicorn emulator against the host build of the same file."""

import ctypes
import re
import shutil
import subprocess
import warnings

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import export_c as ec
from pi_robust import systems

POLES = [(-10, -10), (-50,) * 4]
TS = 1e-4  # the paper's sample time (bench/README.md); at 1e-3 its ZOH loop diverges without limits
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
HOST_CC = shutil.which("gcc") or shutil.which("cc")


def paper(observer="pi", form="zoh", **kw):
    kw.setdefault("input_limits", [(-60.0, 60.0), (-1500.0, 1500.0)])  # u2 saturates at the start
    return pr.IoLinearizingController(pr.ThreeMassChain(), POLES, observer=observer, observer_form=form,
                                      reference=(0.25, 0.3), **kw)


@pytest.fixture(scope="module")
def maglev():
    # two translation units, as conftest builds it (whichever process builds it first)
    return systems.magnetic_levitation().compile(jobs=2)


def maglev_controller(plant, observer="pi", form="zoh"):
    return pr.IoLinearizingController(plant, [(-40.0,) * 3], observer=observer, observer_form=form,
                                      observer_bandwidth=400.0, reference=[0.012], input_limits=[(-10.0, 30.0)])


def recorded_measurements(ctrl, n, *, disturbance, x0=None, ts=TS):
    """The measurements of a sampled closed-loop run (pi_robust.simulate, sample time `ts`), with
    two missing samples (NaN) put in: the sequence both steps replay."""
    res = pr.simulate(ctrl.plant, ctrl, t_final=n * ts, dt=ts / 4, sample_time=ts, record_every=4,
                      disturbance=disturbance, x0=x0)
    y = np.array([ctrl.plant.measure(x) for x in res.x.T[:n]])
    y[n // 3, 0] = np.nan
    y[n // 2, :] = np.nan
    return y


def cpp_steps(ctrl, ys, ts=TS):
    core = ctrl.to_core(ts)
    core.reset(np.nan_to_num(ys[0]))
    us, status = [], []
    for y in ys:
        us.append(np.array(core.step(y)))
        status.append(core.last_evaluation()["status"])
    return np.array(us), np.array(status)


class HostBuild:
    """The exported .c built as a shared library on the host, driven through ctypes."""

    def __init__(self, directory, prefix, precision):
        self.prefix, self.ctype = prefix, (ctypes.c_float if precision == "float" else ctypes.c_double)
        wrapper = directory / f"{prefix}_size.c"
        nr = f"{prefix.upper()}_NR"
        wrapper.write_text(f'#include <stddef.h>\n#include "{prefix}.h"\n'
                           f"size_t {prefix}_state_size(void) {{ return sizeof({prefix}_state); }}\n"
                           f"void {prefix}_write_reference({prefix}_state* s, const {prefix}_real* r) {{\n"
                           f"  for (int i = 0; i < {nr}; ++i) s->reference[i] = r[i];\n}}\n")
        lib = directory / f"lib{prefix}.so"
        subprocess.run([HOST_CC, *C_FLAGS, "-O2", "-ffp-contract=off", "-shared", "-fPIC", "-o", str(lib),
                        str(directory / f"{prefix}.c"), str(wrapper), "-lm"], check=True, capture_output=True)
        self.lib = ctypes.CDLL(str(lib))
        getattr(self.lib, f"{prefix}_state_size").restype = ctypes.c_size_t
        self.size = getattr(self.lib, f"{prefix}_state_size")()
        getattr(self.lib, f"{prefix}_step").restype = ctypes.c_uint

    def run(self, ys, nu, references=None):
        """The step over the measurements `ys`; with `references` (one reference state per sample,
        values and derivatives), each written into s->reference before its step, as firmware does."""
        state = ctypes.create_string_buffer(self.size)
        arr = self.ctype * ys.shape[1]
        getattr(self.lib, f"{self.prefix}_init")(state)
        getattr(self.lib, f"{self.prefix}_reset")(state, arr(*np.nan_to_num(ys[0])))
        us, status = [], []
        for k, y in enumerate(ys):
            if references is not None:
                ref = (self.ctype * len(references[k]))(*references[k])
                getattr(self.lib, f"{self.prefix}_write_reference")(state, ref)
            u = (self.ctype * nu)()
            status.append(getattr(self.lib, f"{self.prefix}_step")(state, arr(*y), u))
            us.append(np.array(u[:], dtype=float))
        return np.array(us), np.array(status)


def relative_error(got, want):
    """Largest deviation per input, relative to that input's largest magnitude over the run."""
    return float(np.max(np.abs(got - want).max(axis=0) / np.abs(want).max(axis=0)))


# ---- the files ---------------------------------------------------------------------------------


@pytest.mark.parametrize("precision", ["double", "float"])
def test_exported_files_compile_warning_free_as_c99_and_as_cpp(tmp_path, precision):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the float32 warning has its own test
        h, c = paper().export_c(tmp_path, TS, precision=precision, prefix="ctl")
    assert (h.name, c.name) == ("ctl.h", "ctl.c")
    text = c.read_text()
    for forbidden in ("malloc", "free(", "printf", "<stdlib.h>", "<stdio.h>", "<string.h>"):
        assert forbidden not in text
    if precision == "float":  # single precision throughout: no double literal, no double function
        assert "fabsf(" in text and " fabs(" not in text
    # and with the warnings an embedded project adds (shadowing, implicit float -> double, conversions)
    subprocess.run([HOST_CC, *C_FLAGS, "-Wshadow", "-Wdouble-promotion", "-Wconversion", "-Wmissing-prototypes",
                    "-c", str(c), "-o", str(tmp_path / "c.o")], check=True)
    cxx = shutil.which("g++") or shutil.which("c++")
    subprocess.run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-c", str(c),
                    "-o", str(tmp_path / "cpp.o")], check=True)


# ---- the host build against the C++ step ------------------------------------------------------


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
@pytest.mark.parametrize("form", ["zoh", "current"])
def test_paper_controller_double_reproduces_the_cpp_step(tmp_path, observer, form):
    ctrl = paper(observer, form)
    ys = recorded_measurements(ctrl, 400, disturbance=[5.0, 0.0, 2.0])
    want_u, want_status = cpp_steps(ctrl, ys)
    ctrl.export_c(tmp_path, TS, prefix="tmc")
    got_u, got_status = HostBuild(tmp_path, "tmc", "double").run(ys, 2)
    np.testing.assert_array_equal(got_status, want_status)
    # the run saturates and has missing samples: both paths are exercised
    assert np.any(want_status & 2) and np.any(want_status & 1)
    assert relative_error(got_u, want_u) <= 1e-12


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
@pytest.mark.parametrize("form", ["zoh", "current"])
def test_maglev_double_reproduces_the_cpp_step(tmp_path, maglev, observer, form):
    ctrl = maglev_controller(maglev, observer, form)
    ys = recorded_measurements(ctrl, 400, disturbance=[0.05], x0=[0.0105, 0.0, 1.05])
    want_u, want_status = cpp_steps(ctrl, ys)
    ctrl.export_c(tmp_path, TS, prefix="maglev")
    got_u, got_status = HostBuild(tmp_path, "maglev", "double").run(ys, 1)
    np.testing.assert_array_equal(got_status, want_status)
    assert np.any(want_status & 1)
    assert relative_error(got_u, want_u) <= 1e-12


# ---- float32 ------------------------------------------------------------------------------------

#: The float export's u against the C++ step's (double) on the recorded runs above, relative to
#: each input's largest magnitude, measured (gcc 12, x86-64, -O2 -ffp-contract=off): paper PI
#: 5.7e-4 (ZOH) / 4.4e-4 (current), Luenberger 8.8e-5 / 9.8e-5; maglev PI 3.1e-4 / 3.4e-4,
#: Luenberger 2.8e-5 / 3.3e-5. The bounds are 10x the largest of each model's.
FLOAT32_BOUND = {"paper": 6e-3, "maglev": 4e-3}


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
@pytest.mark.parametrize("form", ["zoh", "current"])
def test_float32_export_stays_within_its_measured_bound(tmp_path, maglev, observer, form):
    for name, ctrl, dist, x0 in (("paper", paper(observer, form), [5.0, 0.0, 2.0], None),
                                 ("maglev", maglev_controller(maglev, observer, form), [0.05], [0.0105, 0.0, 1.05])):
        ys = recorded_measurements(ctrl, 400, disturbance=dist, x0=x0)
        want_u, want_status = cpp_steps(ctrl, ys)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # these designs are below the warning's tolerance
            ctrl.export_c(tmp_path, TS, precision="float", prefix=f"{name}32")
        got_u, got_status = HostBuild(tmp_path, f"{name}32", "float").run(ys, ctrl.plant.n_inputs)
        np.testing.assert_array_equal(got_status, want_status)
        err = relative_error(got_u, want_u)
        assert 0.0 < err <= FLOAT32_BOUND[name], (name, err)  # > 0: it really ran in float


def test_float32_warning_names_the_observer_and_the_figure(tmp_path):
    """float32_observer_error of the paper's PI-observers at Ts = 1e-3, measured: the 4th-order
    chain's observer loses 9.9e-3 (ZOH) / 3.8e-3 (current) of its estimates' scale at 500 rad/s,
    0.29 / 0.19 at 1500 rad/s (above the 1e-2 tolerance in both forms, the ZOH form more)."""
    zoh = pr.paper_controller("pi", observer_bandwidth=1500.0)
    with pytest.warns(RuntimeWarning) as record:
        zoh.export_c(tmp_path, 1e-3, precision="float")
    messages = [str(w.message) for w in record]
    # the float32 figure, and (observers at 1500 rad/s sampled every 1e-3 s) the loop's instability
    assert len(messages) == 2 and re.search(r"observer 1 \(x3, zoh form\) loses [0-9.e+-]+ of its estimates",
                                            messages[0]) and "is unstable" in messages[1], messages
    figures = {e["name"]: e["error"] for e in ec.float32_observer_error(zoh, 1e-3)}
    assert figures["x3"] > ec.FLOAT32_TOLERANCE
    current = pr.paper_controller("pi", observer_bandwidth=1500.0, observer_form="current")
    assert max(e["error"] for e in ec.float32_observer_error(current, 1e-3)) < figures["x3"]
    with pytest.warns(RuntimeWarning) as record:
        zoh.export_c(tmp_path, 1e-3, precision="double")  # double: no float32 warning, the instability still
    assert ["is unstable" in str(w.message) for w in record] == [True]


@pytest.mark.parametrize("kw, what", [({"reference": (0.25, 0.3), "reference_shaper": 15.0}, "reference_shaper=15 rad/s"),
                                      ({"reference": (pr.Step(0.25, 0.5), 0.3)}, "a reference signal")])
def test_a_reference_signal_the_step_does_not_generate_is_said(tmp_path, kw, what):
    """The shaper and a Step command belong to the loop, not to the step: the export says the
    firmware writes s->reference (the paper's constant reference says nothing: the test above)."""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), pr.PAPER["feedback_poles"], observer_bandwidth=500.0, **kw)
    with pytest.warns(RuntimeWarning, match=what + r".*write the reference state"):
        h, _ = ctrl.export_c(tmp_path, 1e-4)
    assert "reference[" in h.read_text()


@pytest.mark.parametrize("precision", ["double", "float"])
def test_missing_samples_are_counted_up_to_a_cap_not_overflowed(tmp_path, precision):
    """consecutive_missing is a long (32 bits on a Cortex-M: 2.5 days of missing samples at
    10 kHz): it stops at 2^31 - 1, as the C++ count does, and a good sample resets it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the float32 warning has its own test
        paper().export_c(tmp_path, TS, precision=precision, prefix="ctl")
    (tmp_path / "main.c").write_text(
        '#include <math.h>\n#include <stdio.h>\n#include "ctl.h"\n'
        "int main(void) {\n"
        "  ctl_state s; ctl_real y[CTL_NM] = {0.0f, 0.0f, 0.0f}, u[CTL_NU]; int k;\n"
        "  ctl_init(&s); ctl_reset(&s, y);\n"
        "  s.consecutive_missing = 2147483645L;\n"
        "  y[1] = (ctl_real)NAN;\n"
        "  for (k = 0; k < 4; ++k) {\n"
        "    unsigned status = ctl_step(&s, y, u);\n"
        '    printf("%ld %u\\n", s.consecutive_missing, status & CTL_MEASUREMENT_MISSING);\n'
        "  }\n"
        "  y[1] = 0.0f;\n"
        "  ctl_step(&s, y, u);\n"
        '  printf("%ld\\n", s.consecutive_missing);\n'
        "  return 0;\n}\n")
    exe = tmp_path / "count"
    subprocess.run([HOST_CC, *C_FLAGS, "-ftrapv", "-o", str(exe), str(tmp_path / "main.c"), str(tmp_path / "ctl.c"),
                    "-lm"], check=True, capture_output=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split("\n")
    counts = [int(line.split()[0]) for line in lines[:4]]
    assert counts == [2147483646, 2147483647, 2147483647, 2147483647]
    assert all(int(line.split()[1]) != 0 for line in lines[:4])  # each sample still reported missing
    assert lines[4] == "0"
    # the C++ step counts the same sequence alike: one per missing sample, 0 after a good one
    core = paper().to_core(TS)
    core.reset(np.zeros(3))
    counts = []
    for y in [[0.0, np.nan, 0.0]] * 4 + [[0.0, 0.0, 0.0]]:
        core.step(np.array(y))
        counts.append(core.consecutive_missing)
    assert counts == [1, 2, 3, 4, 0]


def test_the_sampled_loop_hands_its_controller_the_whole_reference_state(tmp_path):
    """The sampled `simulate` with a shaped set-point gives the controller, at each sample, the
    reference's values and every derivative up to r_i (x3's up to the fourth): the exported C
    step -- a second implementation of the law -- given the loop's measurements and those
    reference states, as firmware writes them, gives the loop's inputs. (A loop that dropped the
    fourth derivative gave inputs 0.9 % off here, relative to their range, and with
    reference_shaper=20 a tracking error 1 % off, which no tracking test noticed.)"""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), POLES, observer_bandwidth=500.0, reference=(0.25, 0.3),
                                      reference_shaper=15.0)
    n = 300
    res = pr.simulate(ctrl.plant, ctrl, t_final=n * TS, dt=TS, sample_time=TS, record_every=1,
                      disturbance=[5.0, 0.0, 2.0])
    ys, want_u = np.asarray(res.y).T[:n], np.asarray(res.u).T[:n]
    signals = [sig._to_core() for sig in ctrl.reference_signals(initial_output=np.asarray(res.output)[:, 0])]
    orders = [int(r) for r in ctrl.plant.relative_degree]
    references = [np.concatenate([sig.derivatives(k * TS, r) for sig, r in zip(signals, orders)]) for k in range(n)]
    assert all(ref.size == sum(r + 1 for r in orders) for ref in references)
    assert max(abs(ref[-1]) for ref in references) > 100.0  # x3's fourth derivative: in play in this run
    with pytest.warns(RuntimeWarning, match="write the reference state"):
        ctrl.export_c(tmp_path, TS, prefix="shp")
    got_u, _ = HostBuild(tmp_path, "shp", "double").run(ys, 2, references)
    assert relative_error(got_u, want_u) <= 1e-12


# ---- on the Cortex-M4F, emulated ----------------------------------------------------------------


@pytest.fixture(scope="module")
def mcu():
    """bench/mcu_figures.py: the cross build (ziglang) and the emulator (unicorn, pyelftools),
    from the test extra; missing, the tests that need them fail (no skip)."""
    import importlib.util
    from pathlib import Path

    import elftools  # noqa: F401
    import unicorn  # noqa: F401
    import ziglang  # noqa: F401

    path = Path(__file__).resolve().parent.parent / "bench" / "mcu_figures.py"
    spec = importlib.util.spec_from_file_location("mcu_figures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("precision", ["float", "double"])
def test_cortex_m4f_build_in_the_emulator_equals_the_host_build_bit_for_bit(tmp_path, mcu, maglev, precision):
    for name, ctrl, dist, x0 in (("paper", paper("pi", "zoh"), [5.0, 0.0, 2.0], None),
                                 ("maglev", maglev_controller(maglev, "pi", "current"), [0.05], [0.0105, 0.0, 1.05])):
        ys = recorded_measurements(ctrl, 60, disturbance=dist, x0=x0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ctrl.export_c(tmp_path, TS, precision=precision, prefix=name)
        host_u, host_status = HostBuild(tmp_path, name, precision).run(ys, ctrl.plant.n_inputs)
        emulator = mcu.Emulator(mcu.Target(tmp_path, name, precision))
        emu_u, emu_status = emulator.run(ys, ctrl.plant.n_inputs)
        np.testing.assert_array_equal(emu_status, host_status)
        assert np.any(host_status & 1)  # the missing samples ran on the target too
        np.testing.assert_array_equal(emu_u, host_u)  # bit for bit: the same IEEE arithmetic
        # one more step measured: instructions and stack (bench/README.md has the figures)
        _, _, (instructions, stack) = emulator.step(ys[-1], ctrl.plant.n_inputs, measure=True)
        assert 0 < instructions and 0 < stack < mcu.RAM_SIZE


@pytest.mark.parametrize("precision", ["float", "double"])
def test_a_model_with_sin_and_cos_runs_on_the_target_with_compiler_rt(tmp_path, mcu, mechanical, precision):
    """The flexible joint arm's sin and cos come from zig's compiler-rt on the target and from
    glibc on the host: both within an ulp, not required to round alike; measured equal on these
    400 samples (float and double). Asserted: 1e-12 relative in double, 1e-6 in float (the
    float export's own error against the C++ step is 7e-5)."""
    ctrl = pr.IoLinearizingController(mechanical["arm"], [(-20.0,) * 4], observer_form="current",
                                      observer_bandwidth=400.0, reference=(0.5,))
    ys = recorded_measurements(ctrl, 400, disturbance=[0.2, 0.3])
    ctrl.export_c(tmp_path, TS, precision=precision, prefix="arm")
    host_u, host_status = HostBuild(tmp_path, "arm", precision).run(ys, 1)
    emu_u, emu_status = mcu.Emulator(mcu.Target(tmp_path, "arm", precision)).run(ys, 1)
    np.testing.assert_array_equal(emu_status, host_status)
    assert relative_error(emu_u, host_u) <= (1e-6 if precision == "float" else 1e-12)


@pytest.mark.parametrize("export", ["export_c", "export_design"])
def test_an_export_at_an_unstable_sample_time_warns_and_writes(tmp_path, export):
    """Both exports check the sampled loop on the design's model (analysis.sampled_loop_stability):
    the paper's design at 500 rad/s is stable at 2e-4 s and unstable at 3e-4 s and 1e-3 s (its
    largest stable sample time is 0.246 ms, docs/user_guide/analysis.rst)."""
    from pi_robust import analysis

    ctrl = paper(input_limits=None)
    write = (lambda ts, d: ctrl.export_c(d, ts)) if export == "export_c" else \
        (lambda ts, d: ctrl.export_design(d / "design.txt", ts))
    for ts, radius in ((3e-4, 1.0016928851831284), (1e-3, 1.1222202207425855)):
        lin, linear_part = analysis.sampled_loop_stability(ctrl, ts)
        assert not lin.stable and not linear_part and lin.spectral_radius == pytest.approx(radius, rel=1e-6)
        folder = tmp_path / f"{ts:g}"
        folder.mkdir()
        with pytest.warns(RuntimeWarning, match=rf"{export}: at sample_time = {ts!r} s the sampled loop on the "
                                                rf"design's model, linearized at its equilibrium, is unstable "
                                                rf"\(spectral radius {lin.spectral_radius:.6g} > 1\)"):
            write(ts, folder)
        assert sorted(p.name for p in folder.iterdir()) == (["pi_ctrl.c", "pi_ctrl.h"] if export == "export_c"
                                                            else ["design.txt"])  # written all the same
    lin, _ = analysis.sampled_loop_stability(ctrl, 2e-4)
    assert lin.stable and lin.spectral_radius < 1.0
    # the boundary the docs give, 0.246 ms, between the two
    assert analysis.sampled_loop_stability(ctrl, 2.45e-4)[0].stable
    assert not analysis.sampled_loop_stability(ctrl, 2.47e-4)[0].stable
    folder = tmp_path / "stable"
    folder.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to say at a stable sample time
        write(2e-4, folder)


def test_a_design_the_analysis_does_not_cover_is_written_without_the_check(tmp_path):
    """The paper's design with Luenberger observers in the current form is outside the sampled
    analysis (sampled_loop_stability raises, naming why), so its export says nothing of stability;
    the PI design in the ZOH form at the same sample time is inside, unstable, and warns (in the
    current form it is stable there: spectral radius 0.9905)."""
    from pi_robust import analysis

    luenberger = paper(observer="luenberger", form="current", input_limits=None)
    with pytest.raises(ValueError, match="the sampled analysis of the current observer form covers PI-observers"):
        analysis.sampled_loop_stability(luenberger, 1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        luenberger.export_design(tmp_path / "design.txt", 1e-3)
    assert (tmp_path / "design.txt").exists()
    with pytest.warns(RuntimeWarning, match="export_design: at sample_time = 0.001 s .* is unstable"):
        paper(input_limits=None).export_design(tmp_path / "pi.txt", 1e-3)
    current = paper(form="current", input_limits=None)
    lin, _ = analysis.sampled_loop_stability(current, 1e-3)
    assert lin.stable and lin.spectral_radius == pytest.approx(0.9905, abs=1e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        current.export_design(tmp_path / "pi_current.txt", 1e-3)


# ---- bad input ------------------------------------------------------------------------------------


@pytest.mark.parametrize("value, error, match", [
    (0.0, ValueError, "sample_time"), (-1e-3, ValueError, "sample_time"), (float("nan"), ValueError, "sample_time"),
    ("1e-3", TypeError, "sample_time"), (None, TypeError, "sample_time")])
def test_bad_sample_time_is_refused(tmp_path, value, error, match):
    with pytest.raises(error, match=match):
        paper().export_c(tmp_path, value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kw, error, match", [
    ({"precision": "half"}, ValueError, r"precision must be one of \('double', 'float'\)"),
    ({"precision": 32}, ValueError, "precision"),
    ({"prefix": "1ctl"}, ValueError, "prefix must be a C identifier"),
    ({"prefix": "my-ctl"}, ValueError, "prefix must be a C identifier"),
    ({"prefix": "int"}, ValueError, "C keyword"),
    ({"prefix": "__x"}, ValueError, "reserved"),
    ({"prefix": 3}, TypeError, "prefix must be a str")])
def test_bad_precision_or_prefix_is_refused(tmp_path, kw, error, match):
    with pytest.raises(error, match=match):
        paper().export_c(tmp_path, TS, **kw)
    assert list(tmp_path.iterdir()) == []


def test_bad_directory_is_refused_and_the_files_are_written_atomically(tmp_path):
    with pytest.raises(ValueError, match="directory must be an existing directory.*does not exist"):
        paper().export_c(tmp_path / "missing", TS)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"directory must be an existing directory.*\(a file\)"):
        paper().export_c(tmp_path / "file", TS)
    with pytest.raises(TypeError, match="directory must be a path"):
        paper().export_c(3, TS)
    h, c = paper().export_c(tmp_path, TS)
    first = c.read_text()
    paper(observer="luenberger").export_c(tmp_path, TS)  # replaced whole, no temporary left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "pi_ctrl.c", "pi_ctrl.h"]
    assert c.read_text() != first and "LuenbergerObservers" in c.read_text()
    # each file is replaced atomically; a header left from another export is refused by the .c
    old_header = h.read_text()
    paper().export_c(tmp_path, TS)
    h.write_text(old_header)
    proc = subprocess.run([HOST_CC, *C_FLAGS, "-c", str(c), "-o", str(tmp_path / "c.o")], capture_output=True,
                          text=True)
    assert proc.returncode != 0 and "come from different exports" in proc.stderr


class _StandIn:
    """A compiled model's extension without the compiled code: export_c refuses a model by its
    configuration (its structure and reconstruction) before it needs any, so these tests build
    no model."""

    class Model:
        def __init__(self, parameters):
            self.parameters = parameters

    controller_types = {"pi": object, "luenberger": object}


def _stand_in_controller(system, **compile_kw):
    from pi_robust import codegen

    config = codegen.model_config(system, **compile_kw)
    plant = codegen.CompiledModel(system, _StandIn, None, config=config)
    return pr.IoLinearizingController(plant, [(-2.0,) * r for r in system.relative_degree])


def test_a_function_c99_lacks_is_named(tmp_path):
    import sympy as sp

    from pi_robust.symbolic import ControlAffineSystem

    x1, x2, u = sp.symbols("x1 x2 u")
    system = ControlAffineSystem([x1, x2], [u], [x2, -sp.besselj(0, x1) - x2], [[0], [1]], [x1], name="Bessel")
    ctrl = _stand_in_controller(system)
    with pytest.raises(ValueError, match="uses a function C99 lacks \\(besselj\\)"):
        ctrl.export_c(tmp_path, TS)
    assert list(tmp_path.iterdir()) == []


def test_the_mcu_example_holds_what_its_script_writes_and_builds(tmp_path):
    """examples/mcu: the committed paper_ctrl.h/.c are what export.py writes today, and main.c
    with them compiles warning-free and links on the host (the firmware stubs included)."""
    import importlib.util
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "examples" / "mcu"
    spec = importlib.util.spec_from_file_location("mcu_export", folder / "export.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    h, c = module.export(tmp_path)
    assert h.read_text() == (folder / "paper_ctrl.h").read_text()
    assert c.read_text() == (folder / "paper_ctrl.c").read_text()
    subprocess.run([HOST_CC, *C_FLAGS, f"-I{tmp_path}", str(folder / "main.c"), str(c), "-o", str(tmp_path / "fw"),
                    "-lm"], check=True)


# ---- the other reconstructions: Newton's method, integrated zero dynamics -----------------------


@pytest.fixture(scope="module")
def maglev_newton():
    """The levitation reconstructed by Newton's method (the conftest's build of it)."""
    system = systems.magnetic_levitation()
    system.name = "MagneticLevitationNewton"
    return system.compile(reconstruction="newton")


@pytest.fixture(scope="module")
def tank():
    """The quadruple tank: two zero-dynamics coordinates (h3, h4) the controller integrates."""
    return systems.quadruple_tank().compile()


TANK_TS = 0.1  # [s]: the tank's time constants are minutes


def tank_controller(plant, observer="pi", form="zoh"):
    y0 = plant.output(plant.default_state)
    return pr.IoLinearizingController(plant, [(-0.05,), (-0.05,)], observer=observer, observer_form=form,
                                      observer_bandwidth=0.5, reference=tuple(np.asarray(y0) + 1.0))


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
@pytest.mark.parametrize("form", ["zoh", "current"])
def test_newton_and_zero_dynamics_models_reproduce_the_cpp_step(tmp_path, maglev_newton, tank, observer, form):
    """Newton's method (12 iterations at most, from the warm start, then from the operating
    point) and the RK4 step of the zero dynamics with x^ at every stage, as the C++ step: in
    double to 1e-12 relative (measured: 4e-16 and 2e-15)."""
    cases = (("newton", maglev_controller(maglev_newton, observer, form), [0.05], [0.0105, 0.0, 1.05], TS),
             ("tank", tank_controller(tank, observer, form), [2.0, -1.5], None, TANK_TS))
    for name, ctrl, dist, x0, ts in cases:
        ys = recorded_measurements(ctrl, 400, disturbance=dist, x0=x0, ts=ts)
        want_u, want_status = cpp_steps(ctrl, ys, ts)
        ctrl.export_c(tmp_path, ts, prefix=name)
        got_u, got_status = HostBuild(tmp_path, name, "double").run(ys, ctrl.plant.n_inputs)
        np.testing.assert_array_equal(got_status, want_status)
        assert relative_error(got_u, want_u) <= 1e-12, name
    assert "newton(chains, s)" in (tmp_path / "newton.c").read_text()
    assert "zero_dynamics_stage" in (tmp_path / "tank.c").read_text()


@pytest.fixture(scope="module")
def mechanical():
    """Generated models of the mechanical class (extra velocity observers, the joint
    linearization): the paper's plant from sympy, and the flexible joint arm (sin of an angle)."""
    return {"tmc": systems.three_mass_chain().compile(), "arm": systems.flexible_joint_arm().compile()}


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
def test_generated_mechanical_models_reproduce_the_cpp_step(tmp_path, mechanical, observer):
    cases = (("tmc", pr.IoLinearizingController(mechanical["tmc"], POLES, observer=observer, reference=(0.25, 0.3),
                                                 input_limits=[(-60.0, 60.0), (-1500.0, 1500.0)]), [5.0, 0.0, 2.0]),
             ("arm", pr.IoLinearizingController(mechanical["arm"], [(-20.0,) * 4], observer=observer,
                                                 observer_form="current", observer_bandwidth=400.0,
                                                 reference=(0.5,)), [0.2, 0.3]))
    for name, ctrl, dist in cases:
        ys = recorded_measurements(ctrl, 400, disturbance=dist)
        want_u, want_status = cpp_steps(ctrl, ys)
        ctrl.export_c(tmp_path, TS, prefix=name)
        got_u, got_status = HostBuild(tmp_path, name, "double").run(ys, ctrl.plant.n_inputs)
        np.testing.assert_array_equal(got_status, want_status)
        assert relative_error(got_u, want_u) <= 1e-12, name
    assert "sin(" in (tmp_path / "arm.c").read_text() and "sin" in (tmp_path / "arm.h").read_text()


def test_every_model_the_suite_compiles_exports_and_reproduces_the_cpp_step(tmp_path, compiled):
    """Every generated model of the suite (conftest's builds: mechanical, general, Newton, zero
    dynamics, measured states, a Piecewise): exported in double, warning-free, equal to the C++
    step to 1e-12 relative on 150 measurements around the operating point (a slow sine on every
    sensor, one missing sample), PI-observers in the current form."""
    ts = 1e-3
    k = np.arange(150)
    for name, plant in compiled.items():
        ctrl = pr.IoLinearizingController(plant, [(-5.0,) * r for r in plant.relative_degree],
                                          observer_form="current")
        y0 = np.asarray(plant.measure(plant.default_state), dtype=float)
        ys = y0 + 1e-3 * (1.0 + np.abs(y0)) * np.sin(2 * np.pi * k / 150)[:, None]
        ys[70, 0] = np.nan
        want_u, want_status = cpp_steps(ctrl, ys, ts)
        ctrl.export_c(tmp_path, ts, prefix=f"m_{name}")
        got_u, got_status = HostBuild(tmp_path, f"m_{name}", "double").run(ys, plant.n_inputs)
        np.testing.assert_array_equal(got_status, want_status, err_msg=name)
        scale = np.maximum(np.abs(want_u).max(axis=0), 1e-300)
        assert np.max(np.abs(got_u - want_u).max(axis=0) / scale) <= 1e-12, name


def test_a_dynamic_extension_exports_its_plant_side_and_it_reproduces_sampled_step(tmp_path, compiled):
    """Issue 21: the extended unicycle's export has P_plant_step, SampledStep in C: the plant's
    measurements (x, y) in, the plant's inputs (v, w) out, the speed integrator inside. On 320
    samples of a closed-loop run (one missing sample; from sample 300 on, x read 1 m too far,
    so the speed is driven through v = 0, the extension's singular surface: det Gamma = v) it
    gives SampledStep's inputs to 1e-13 relative and the same status bits, the singular
    decoupling flagged from the crossing on in both, and its integrator the same value; a plant
    with no extension exports no plant side (the paper's, above)."""
    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=(0.3, 0.2),
                                      observer_form="current")
    ts, n = 1e-3, 320
    step = ctrl.to_step(ts)
    x = np.zeros(3)  # the unicycle as written, driven by the step (k_w = 1, no slip)
    ys, want_u, want_status = [], [], []
    step.reset(x[:2])
    for k in range(n):
        y = x[:2].copy()
        if k == 120:
            y[0] = np.nan
        if k >= 300:
            y[0] += 1.0
        u = step.step(y)
        ys.append(y), want_u.append(u), want_status.append(step.last_evaluation()["status"])
        x = x + ts * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
    ys, want_u = np.array(ys), np.array(want_u)
    assert want_status[120] & 1 and not want_status[119]
    singular = [k for k, st in enumerate(want_status) if st & pr.loop.STATUS_BITS["singular_decoupling"]]
    assert 300 < singular[0] < 310 and singular == list(range(singular[0], n))
    assert step.integrator_state[0] < 0.0  # (the held extended input keeps the speed falling)
    h, c = ctrl.export_c(tmp_path, ts, prefix="uni")
    assert "uni_plant_step" in h.read_text() and "#define UNI_NP 2" in h.read_text()
    wrapper = tmp_path / "uni_size.c"
    wrapper.write_text('#include <stddef.h>\n#include "uni.h"\n'
                       "size_t uni_plant_size(void) { return sizeof(uni_plant_state); }\n"
                       "double uni_xi(const uni_plant_state* s) { return s->xi[0]; }\n")
    lib = tmp_path / "libuni.so"
    subprocess.run([HOST_CC, *C_FLAGS, "-O2", "-ffp-contract=off", "-shared", "-fPIC", "-o", str(lib), str(c),
                    str(wrapper), "-lm"], check=True, capture_output=True)
    so = ctypes.CDLL(str(lib))
    so.uni_plant_size.restype, so.uni_plant_step.restype, so.uni_xi.restype = ctypes.c_size_t, ctypes.c_uint, \
        ctypes.c_double
    state = ctypes.create_string_buffer(so.uni_plant_size())
    arr = ctypes.c_double * 2
    so.uni_plant_init(state)
    so.uni_plant_reset(state, arr(*ys[0]))
    got_u, got_status = [], []
    for y in ys:
        u = arr()
        got_status.append(so.uni_plant_step(state, arr(*y), u))
        got_u.append(u[:])
    np.testing.assert_array_equal(got_status, want_status)
    assert relative_error(np.array(got_u), want_u) <= 1e-13
    assert so.uni_xi(state) == pytest.approx(step.integrator_state[0], rel=1e-13)
    paper().export_c(tmp_path, TS, prefix="plain")
    assert "plant_step" not in (tmp_path / "plain.h").read_text() + (tmp_path / "plain.c").read_text()
