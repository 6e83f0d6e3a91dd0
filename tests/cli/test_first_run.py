"""A newcomer's first run: the version, a missing SUMO, an --out that cannot be written or whose
disk is full, and a reproduction stopped by SIGTERM that resumes. Each error is one line on
stderr with the fix, exit status 2, no traceback."""

import errno
import importlib
import shutil
import signal
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

import pytest

from signalsight import __version__
from signalsight.cli import main
from signalsight.experiments.paper import reproduce_run

TRUTH = ["reproduce", "--sensor", "truth", "--duration", "30", "--jobs", "1", "--quiet"]


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


def test_the_version_is_the_package_metadata(capsys):
    assert __version__ == version("signalsight")
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == version("signalsight")


def test_a_missing_sumo_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    for name in ("sumo", "libsumo"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails as if not installed
    monkeypatch.delenv("SUMO_HOME", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no netconvert on PATH either
    assert main([*TRUTH, "--out", str(tmp_path / "out")]) == 2
    err = one_line(capsys)
    assert "pip install eclipse-sumo" in err


def test_a_missing_sumolib_says_how_to_install_it(monkeypatch, capsys):
    app = importlib.import_module("signalsight.cli.app")  # the module, not its Typer

    def boom(*args, **kwargs):
        raise ModuleNotFoundError("No module named 'sumolib'", name="sumolib")

    monkeypatch.setattr(app, "app", boom)
    assert main(["reproduce"]) == 2
    assert "pip install eclipse-sumo libsumo sumolib" in one_line(capsys)


def test_an_out_that_is_a_file_is_refused_before_any_run(capsys, tmp_path):
    target = tmp_path / "results"
    target.write_text("not a directory")
    assert main([*TRUTH, "--out", str(target)]) == 2
    assert "is a file, expected a directory" in one_line(capsys)


def test_an_unwritable_out_names_the_fix(monkeypatch, capsys, tmp_path):
    def denied(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "write_bytes", denied)  # root writes anywhere: refuse it here
    assert main([*TRUTH, "--out", str(tmp_path / "out")]) == 2
    err = one_line(capsys)
    assert "is not writable (Permission denied)" in err and "--out ~/" in err


def test_a_nearly_full_disk_is_refused_before_any_run(monkeypatch, capsys, tmp_path):
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(
        reproduce_run.shutil, "disk_usage", lambda p: usage._replace(free=3_000_000)
    )
    assert main([*TRUTH, "--out", str(tmp_path / "out")]) == 2
    err = one_line(capsys)
    assert "only 3 MB free" in err and "free some space" in err


def test_a_disk_that_fills_while_writing_is_one_line(monkeypatch, capsys, tmp_path):
    import signalsight.experiments.paper.reproduce as rp

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out/results.json"))

    monkeypatch.setattr(rp, "write_outputs", full)
    from ..experiments.paper.test_reproduce import fake_result

    def reproduce(*, base, cache=None, **kwargs):
        from signalsight.sim.scenario import RingScenario

        job = rp.Job(RingScenario(22, 24, label="0.100"), base)
        result = fake_result(job.scenario, base)
        return rp.Reproduction([], {job.key: result}, 0, 30.0, 1679.0, "paper", "paper", 0.1)

    monkeypatch.setattr(rp, "reproduce", reproduce)
    assert main([*TRUTH, "--out", str(tmp_path / "out")]) == 2
    err = one_line(capsys)
    assert "no space left on the device while writing" in err and "free some space" in err


@pytest.mark.sumo
@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["sigterm", "ctrl-c"]
)
def test_a_stop_keeps_the_finished_runs_exits_non_zero_and_a_rerun_resumes(
    tmp_path, signum, status
):
    """A real reproduction (truth sensor, one worker) stopped by SIGTERM or Ctrl-C (SIGINT) once
    some runs have finished; the same command then runs only what is missing."""
    out = tmp_path / "results"
    argv = [
        sys.executable, "-m", "signalsight", "reproduce", "--sensor", "truth", "--jobs", "1",
        "--duration", "300", "--out", str(out),
    ]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    runs = out / "runs"
    deadline = time.monotonic() + 600  # a loaded machine runs them slowly
    while time.monotonic() < deadline and len(list(runs.glob("*.pkl"))) < 2:
        time.sleep(0.1)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    kept = len(list(runs.glob("*.pkl")))
    assert proc.returncode == status, err
    assert 2 <= kept < 21, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("signalsight: interrupted after") and "resume" in last, err
    assert "Traceback" not in err
    assert not (out / "results.json").exists()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert sum("kept from an earlier run" in line for line in lines) == kept
    assert sum(" done, " in line for line in lines) == 21  # one line per run (not a terminal)
    assert (out / "results.json").exists() and len(list(runs.glob("*.pkl"))) == 21


def test_progress_lines_when_stderr_is_not_a_terminal_and_none_with_quiet(capsys, monkeypatch):
    from signalsight.cli.common import RunProgress

    shown = RunProgress("reproduce", terminal=False)
    shown.start("runs", total=3, total_weight=3.0)
    shown.finished("runs", "0.100 fixed", wall_s=1.25)
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [lines[0]] and lines[0].startswith("reproduce: runs 1/3 done, 2 left: ")
    assert "0.100 fixed in 1.2 s" in lines[0] and "ETA " in lines[0]
    quiet = RunProgress("reproduce", terminal=False, quiet=True)
    quiet.start("runs", total=1)
    quiet.finished("runs", "x")
    assert capsys.readouterr().err == ""


def test_the_eta_weighs_the_runs(monkeypatch):
    from signalsight.cli import common

    clock = iter([0.0, 10.0, 10.0])
    monkeypatch.setattr(common.time, "monotonic", lambda: next(clock))
    shown = common.RunProgress("x", terminal=False, quiet=True)
    shown.start("runs", total=3, total_weight=12.0)  # one run of weight 10, two of 1
    shown.finished("runs", "the long run", weight=10.0)
    assert shown.eta_s("runs") == pytest.approx(10.0 * 2.0 / 10.0)


def test_the_console_script_runs_as_a_module():
    done = subprocess.run(
        [sys.executable, "-m", "signalsight", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0 and done.stdout.strip() == __version__


@pytest.mark.sumo
def test_compare_shows_one_line_per_run_and_nothing_with_quiet(capsys):
    argv = [
        "compare", "--scenarios", "80/20", "--controllers", "fixed", "--seeds", "2",
        "--tune-seeds", "0", "--duration", "30", "--workers", "1", "--sensor", "truth",
    ]  # fmt: skip
    assert main(argv) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("compare: ")]
    assert len(lines) == 2 and lines[-1].startswith("compare: evaluating 2/2 done, 0 left")
    assert main([*argv, "--quiet"]) == 0
    assert "compare: " not in capsys.readouterr().err
