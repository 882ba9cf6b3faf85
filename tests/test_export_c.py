"""Issue 23: the controller as dependency-free C99 (pi_robust.export_c), checked against the C++
step on the host (double to 1e-12, float32 within its measured bound) and, cross-compiled for a
Cortex-M4F with PyPI's ziglang, in the unicorn emulator against the host build of the same file."""

import ctypes
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import export_c as ec
from pi_robust import systems

POLES = [(-10, -10), (-50,) * 4]
TS = 1e-3
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
HOST_CC = shutil.which("gcc") or shutil.which("cc")


def paper(observer="pi", form="zoh", **kw):
    kw.setdefault("input_limits", [(-60.0, 60.0), (-400.0, 400.0)])
    return pr.IoLinearizingController(pr.ThreeMassChain(), POLES, observer=observer, observer_form=form,
                                      reference=(0.25, 0.3), **kw)


@pytest.fixture(scope="module")
def maglev():
    return systems.magnetic_levitation().compile()


def maglev_controller(plant, observer="pi", form="zoh"):
    return pr.IoLinearizingController(plant, [(-40.0,) * 3], observer=observer, observer_form=form,
                                      observer_bandwidth=400.0, reference=[0.012], input_limits=[(-10.0, 30.0)])


def recorded_measurements(ctrl, n, *, disturbance, x0=None):
    """The measurements of a sampled closed-loop run (pi_robust.simulate, sample time TS), with
    two missing samples (NaN) put in: the sequence both steps replay."""
    res = pr.simulate(ctrl.plant, ctrl, t_final=n * TS, dt=TS / 4, sample_time=TS, record_every=4,
                      disturbance=disturbance, x0=x0)
    y = np.array([ctrl.plant.measure(x) for x in res.x.T[:n]])
    y[n // 3, 0] = np.nan
    y[n // 2, :] = np.nan
    return y


def cpp_steps(ctrl, ys):
    core = ctrl.to_core(TS)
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
        wrapper.write_text(f'#include <stddef.h>\n#include "{prefix}.h"\n'
                           f"size_t {prefix}_state_size(void) {{ return sizeof({prefix}_state); }}\n")
        lib = directory / f"lib{prefix}.so"
        subprocess.run([HOST_CC, *C_FLAGS, "-O2", "-ffp-contract=off", "-shared", "-fPIC", "-o", str(lib),
                        str(directory / f"{prefix}.c"), str(wrapper), "-lm"], check=True, capture_output=True)
        self.lib = ctypes.CDLL(str(lib))
        getattr(self.lib, f"{prefix}_state_size").restype = ctypes.c_size_t
        self.size = getattr(self.lib, f"{prefix}_state_size")()
        getattr(self.lib, f"{prefix}_step").restype = ctypes.c_uint

    def run(self, ys, nu):
        state = ctypes.create_string_buffer(self.size)
        arr = self.ctype * ys.shape[1]
        getattr(self.lib, f"{self.prefix}_init")(state)
        getattr(self.lib, f"{self.prefix}_reset")(state, arr(*np.nan_to_num(ys[0])))
        us, status = [], []
        for y in ys:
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
    subprocess.run([HOST_CC, *C_FLAGS, "-c", str(c), "-o", str(tmp_path / "c.o")], check=True)
    cxx = shutil.which("g++") or shutil.which("c++")
    subprocess.run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-c", str(c),
                    "-o", str(tmp_path / "cpp.o")], check=True)


# ---- the host build against the C++ step ------------------------------------------------------


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
@pytest.mark.parametrize("form", ["zoh", "current"])
def test_paper_controller_double_reproduces_the_cpp_step(tmp_path, observer, form):
    ctrl = paper(observer, form)
    ys = recorded_measurements(ctrl, 300, disturbance=[5.0, 0.0, 2.0])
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
    ys = recorded_measurements(ctrl, 300, disturbance=[0.05], x0=[0.0105, 0.0, 1.05])
    want_u, want_status = cpp_steps(ctrl, ys)
    ctrl.export_c(tmp_path, TS, prefix="maglev")
    got_u, got_status = HostBuild(tmp_path, "maglev", "double").run(ys, 1)
    np.testing.assert_array_equal(got_status, want_status)
    assert np.any(want_status & 1)
    assert relative_error(got_u, want_u) <= 1e-12
