"""Bad input and faults at the edges: output folders of ``nspi export`` and ``nspi tune``, the
exported C API's parameter bounds, every scenario's bounds, tuning ranges, cache directories."""

from __future__ import annotations

import ctypes
import errno
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nspi_sym import cli, scenarios
from nspi_sym.errors import ConfigError

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")


def nspi(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


EXPORT = ("export", "single-agent", "--controller", "pd", "--set", "T=0.5")
TUNE_BASE = ("tune", "single-agent", "--controller", "pi", "--budget", "1", "--trials-per-point", "1", "--quiet")
TUNE_BASE += ("--objective", "final_error", "--set", "T=0.1", "--set", "damping=0.0", "--set", "sampler.threads=1")
TUNE_BASE += ("--workers", "1")
TUNE = (*TUNE_BASE, "--range", "pi.samples=16:32", "--range", "pi.horizon=5:10")

# ------------------------------------------------------------------------------ export's folder

USER_FILES = {
    "Makefile": "all:\n\techo mine\n",
    "main.c": "int main(void) { return 0; }\n",
    "CMakeLists.txt": "project(mine)\n",
    "example": "#!/bin/sh\n",
    "mylib.o": "object",
    "notes.txt": "my notes\n",
}


def test_export_refuses_a_folder_of_user_files_and_deletes_nothing(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    for name, text in USER_FILES.items():
        (out / name).write_text(text)
    code, _, err = nspi(capsys, *EXPORT, "--out", out)
    assert code == 2 and "Traceback" not in err
    assert "is not empty and no export wrote it" in err and "Makefile, example, main.c, mylib.o" in err
    assert {p.name: p.read_text() for p in out.iterdir()} == USER_FILES  # nothing replaced, nothing deleted


@pytest.mark.slow
def test_re_export_replaces_only_its_own_files(tmp_path, capsys):
    out = tmp_path / "c"
    code, _, err = nspi(capsys, *EXPORT, "--out", out)
    assert code == 0, err
    listed = (out / "nspi-export-files.txt").read_text().split()
    assert {"Makefile", "main.c", "nspi_model.c", "example", "libnspi_controller.a", "nspi_model.o"} <= set(listed)
    (out / "notes.txt").write_text("mine\n")  # the user's, in the export's folder
    (out / "mylib.o").write_text("mine\n")
    (out / "example").write_text("a build of the earlier design\n")  # listed: stale, deleted
    code, printed, err = nspi(capsys, *EXPORT, "--out", out)
    assert code == 0, err
    assert "replaced the earlier export" in printed and "others kept" in printed
    assert (out / "notes.txt").read_text() == "mine\n" and (out / "mylib.o").read_text() == "mine\n"
    assert not (out / "example").exists() and (out / "Makefile").exists()


@pytest.mark.parametrize("command", ["export", "tune"])
def test_out_under_a_file_or_read_only_is_a_clear_error(tmp_path, capsys, monkeypatch, command):
    pytest.importorskip("optuna") if command == "tune" else None
    argv = EXPORT if command == "export" else TUNE
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = nspi(capsys, *argv, "--out", blocker / "sub")
    assert code == 2 and "is a file, so no directory can be created under it" in err and "Traceback" not in err
    code, _, err = nspi(capsys, *argv, "--out", blocker)
    assert code == 2 and "exists and is not a directory" in err
    # a read-only mount: the write probe fails as the kernel makes it fail (also as root)
    from nspi_sym.campaigns import outdir

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(outdir.tempfile, "mkdtemp", read_only)
    code, _, err = nspi(capsys, *argv, "--out", tmp_path / "ro" / "out")
    assert code == 2 and "cannot create files in" in err and "(a read-only file system)" in err
    assert "Traceback" not in err and not (tmp_path / "ro").exists()


# ------------------------------------------------------------------------------ C API bounds


@pytest.mark.slow
@needs_cc
def test_the_c_api_refuses_what_the_command_line_refuses(tmp_path, capsys):
    """Negative gains and weights: --set refuses them, and so does nspi_controller_set_param."""
    code, _, err = nspi(capsys, "run", "single-agent", "--set", "obstacle_kp=-5", "--out", tmp_path / "r")
    assert code == 2 and "'obstacle_kp' = -5" in err
    out = tmp_path / "c"
    assert nspi(capsys, "export", "single-agent", "--controller", "pi", "--set", "T=0.5", "--out", out)[0] == 0
    assert "-8" in (out / "nspi_controller.h").read_text()
    proc = subprocess.run(["make", "-C", str(out), "libnspi_controller.so"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lib = ctypes.CDLL(str(out / "libnspi_controller.so"))
    lib.nspi_controller_new.restype = ctypes.c_void_p
    lib.nspi_controller_new.argtypes = [ctypes.c_void_p]
    lib.nspi_controller_set_param.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int]
    lib.nspi_controller_get_param.argtypes = lib.nspi_controller_set_param.argtypes
    lib.nspi_controller_free.argtypes = [ctypes.c_void_p]
    lib.nspi_status_string.restype = ctypes.c_char_p
    c = lib.nspi_controller_new(None)
    assert c

    def set_param(name: bytes, value: float) -> int:
        v = np.array([value])
        return lib.nspi_controller_set_param(c, name, v.ctypes.data, 1)

    scen = scenarios.get("single-agent")
    for name in (b"obstacle_kp", b"cost.weight"):
        with pytest.raises(ConfigError):
            scen.values({name.decode(): -1.0})
        assert set_param(name, -5.0) == -8, name
        assert set_param(name, 2.0) == 0, name
    assert set_param(b"obstacle.kp", -1.0) == -8  # the hierarchy's name of the same parameter
    assert lib.nspi_status_string(-8) == b"parameter value outside its bounds"
    got = np.zeros(1)
    assert lib.nspi_controller_get_param(c, b"obstacle_kp", got.ctypes.data, 1) == 0 and got[0] == 2.0
    lib.nspi_controller_free(c)


# ------------------------------------------------------------------------------ tuning ranges


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("pi.horizon=-5:-1", "parameter 'pi.horizon' = -5 must be >= 0"),
        ("pi.samples=16:2000000000", "parameter 'pi.samples' = 2000000000 is above its limit"),
        ("cost.clearance_weight=-5:5", "parameter 'cost.clearance_weight' = -5.0 must be >= 0"),
    ],
)
def test_a_range_outside_the_parameters_values_is_refused_before_the_first_point(tmp_path, capsys, text, message):
    pytest.importorskip("optuna")
    argv = TUNE_BASE
    out = tmp_path / "t"
    code, _, err = nspi(capsys, *argv, "--range", text, "--out", out)
    assert code == 2 and "Traceback" not in err
    assert f"--range {text.split('=')[0]}=" in err and message in err and "choose a range inside them" in err
    assert not out.exists()  # nothing started: no study, no points
    code, _, err = nspi(capsys, *argv, "--range", text, "--out", out, "--resume")
    assert code == 2 and message in err


# ------------------------------------------------------------------------------ every scenario's bounds

SIGNED = {"start_speed"}  # numbers that may be negative (a speed backwards); every other one has a bound
NEVER_NEGATIVE = ("tolerance", "samples", "horizon", "T", "dt", "_kp", "_kd", "weight", "damping", "noise_variance")


def _scalar_parameters():
    for name in scenarios.names():
        for pname, spec in scenarios.get(name).parameters.items():
            d = spec.default
            if not isinstance(d, bool) and isinstance(d, (int, float)) and spec.choices is None:
                yield name, pname


@pytest.mark.parametrize(("scenario", "name"), list(_scalar_parameters()))
def test_every_scenario_refuses_a_negative_where_its_parameter_cannot_be_negative(scenario, name):
    """``panda-reach --set tolerance=-1`` ran and could never succeed: every scalar parameter of
    every scenario declares its bound (ScenarioParam minimum/positive), checked before a build."""
    scen = scenarios.get(scenario)
    if name in SIGNED:
        assert not any(k in name for k in NEVER_NEGATIVE)
        return
    negative = -1 if isinstance(scen.parameters[name].default, int) else -1.0
    with pytest.raises(ConfigError, match=f"parameter '{name}' = -1"):
        scen.values({name: negative})


@pytest.mark.parametrize("levels", [None, 3, "obstacle"])
def test_a_hierarchy_without_a_list_of_levels_is_named(levels):
    import nspi_sym as ns

    with pytest.raises(ConfigError, match=r"levels=.* must be a list of \(task, controller\) pairs"):
        ns.Hierarchy(ns.models.unicycle(), levels)


# ------------------------------------------------------------------------------ compile cache


def test_an_unwritable_cache_falls_back_to_a_private_one_with_one_warning(tmp_path, monkeypatch):
    """NSPI_SYM_CACHE on a read-only mount (the write probe fails as the kernel makes it fail)."""
    import warnings

    import casadi as ca

    from nspi_sym.codegen import compile as compile_module

    cache = tmp_path / "ro-cache"
    cache.mkdir()
    monkeypatch.setenv("NSPI_SYM_CACHE", str(cache))
    monkeypatch.delenv("NSPI_SYM_NO_COMPILE", raising=False)
    monkeypatch.setattr(compile_module, "_private_cache", {})
    monkeypatch.setattr(compile_module, "_loaded", {})

    def read_only(path):
        if Path(path) == cache:
            raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(compile_module, "_writable", read_only)
    x = ca.SX.sym("x")
    fn = ca.Function("nspi_faults_cache_probe", [x], [x * x + 1.0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = compile_module.cache_dir()
        again = compile_module.cache_dir()
        compiled = compile_module.compile_function(fn)
    messages = [str(w.message) for w in caught if "compile cache" in str(w.message)]
    assert len(messages) == 1 and "Read-only file system" in messages[0] and "NSPI_SYM_CACHE" in messages[0]
    assert first == again and first != cache and first.is_dir()
    assert float(compiled(3.0)) == 10.0
    assert list(cache.iterdir()) == []  # nothing was written into the read-only cache


# ------------------------------------------------------------------------------ Dask scheduler address


@pytest.mark.slow
def test_a_bad_scheduler_address_is_one_clear_error_and_nothing_at_exit(tmp_path):
    """``--scheduler not-an-address``: the clear error, then no half-connected Client whose
    ``__del__`` waits at interpreter exit and prints a TimeoutError traceback."""
    import sys

    pytest.importorskip("distributed")
    argv = [sys.executable, "-m", "nspi_sym", "run", "single-agent", "--scheduler", "not-an-address"]
    proc = subprocess.run([*argv, "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert "cannot reach a Dask scheduler at 'not-an-address'" in proc.stderr
    assert "Traceback" not in proc.stderr and "TimeoutError" not in proc.stderr, proc.stderr[-2000:]


# ------------------------------------------------------------------------------ a full disk at the report


@pytest.mark.slow
def test_a_full_disk_while_the_figures_are_written_marks_the_report_missing_and_resume_writes_it(tmp_path, monkeypatch):
    import json

    from matplotlib.figure import Figure

    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.spec import make_spec
    from nspi_sym.errors import CampaignError

    spec = make_spec("run", "single-agent", ["pd"], 1, 0, {"T": 0.5})
    out = tmp_path / "c"
    real = Figure.savefig

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full)
    with pytest.raises(CampaignError, match=r"writing the figures and report failed .*No space left.*--resume"):
        run_campaign(spec, out, workers=1, quiet=True)
    record = json.loads((out / "campaign.json").read_text())
    assert record["report"] == "missing" and (out / "summary.json").exists() and not (out / "report.md").exists()
    monkeypatch.setattr(Figure, "savefig", real)
    done = run_campaign(spec, out, workers=1, quiet=True, resume=True)
    assert (done.computed, done.reused) == (0, 1)
    assert json.loads((out / "campaign.json").read_text())["report"] == "written" and (out / "report.html").exists()
