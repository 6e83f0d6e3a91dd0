"""ATSPM measures through the atspm package: its own field sample, our simulated logs held
against SUMO's truth, and the command's errors."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from signalsight.cli import main
from signalsight.control.hires import read_hires

atspm = pytest.importorskip("atspm", reason="the ATSPM measures need signalsight[atspm]")


@pytest.fixture(scope="module")
def field_sample(tmp_path_factory):
    """``atspm``'s bundled sample: two hours of real events from a real controller (ODOT device
    1136), with its detector configuration."""
    from atspm import sample_data

    d = tmp_path_factory.mktemp("atspm_sample")
    raw, config = sample_data.data.df(), sample_data.config.df()
    raw.to_parquet(d / "sample.parquet")
    config.to_csv(d / "sample_config.csv", index=False)
    return d, raw


def test_the_field_sample_runs_through_the_command(field_sample, capsys):
    d, raw = field_sample
    out = d / "out"
    argv = ["atspm", str(d / "sample.parquet"), "--detectors", str(d / "sample_config.csv")]
    assert main([*argv, "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["events"] == len(raw)
    phases = doc["phases"]
    assert set(phases) >= {"2", "6"}
    for phase, row in phases.items():
        # the terminations atspm counts are the controller's own 4 / 5 / 6 events, phase by phase
        own = raw[(raw["Parameter"] == int(phase)) & raw["EventId"].isin([4, 5, 6])]
        counted = sum(row.get("terminations", {}).values())
        assert counted == len(own.drop_duplicates()), phase
        if row.get("aog") is not None:
            assert 0 <= row["aog"] <= 1
        if "cycles" in row:
            assert 0 <= row["split_failures"] <= row["cycles"]
    for name in ("pcd.png", "split_monitor.png", "atspm.json", "arrival_on_green.csv"):
        assert (out / name).stat().st_size > 0, name


def _run(tmp_path, scenario, controller, **config):
    from signalsight.experiments.evaluate.atspm_measures import compute, cross_check
    from signalsight.sim.run_types import RunConfig
    from signalsight.sim.runner import run

    log = tmp_path / f"{controller}.csv"
    result = run(
        scenario,
        RunConfig(controller=controller, sensor="truth", hires_log=str(log), **config),
        workdir=tmp_path / f"run-{controller}",
    )
    return result, cross_check(compute(log), result.hires["truth"])


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    from signalsight.sim.fourarm import build_four_arm
    from signalsight.sim.netscenario import load_sumocfg

    j = build_four_arm(tmp_path_factory.mktemp("four_arm_atspm"), end_s=900.0)
    return load_sumocfg(j.sumocfg)


@pytest.mark.sumo
@pytest.mark.slow
@pytest.mark.reference
@pytest.mark.parametrize("controller", ["fixed", "actuated", "lookahead"])
def test_arrivals_on_green_agree_with_sumos_truth_within_2_points(four_arm, tmp_path, controller):
    """The log's arrivals on green (advance detectors, shifted by the travel time at the speed
    limit) against each vehicle's undelayed stop-line arrival in SUMO, over seeds 0-2: the
    issue's 2 %."""
    diffs = []
    for seed in range(3):
        result, check = _run(tmp_path / str(seed), four_arm, controller, seed=seed)
        assert check["aog"] is not None and check["aog_truth"] is not None
        diffs.append(check["aog_diff_pp"])
        log = read_hires(result.hires["log"])
        codes = set(log["EventId"])
        assert {1, 7, 8, 9, 10, 11, 43, 44, 81, 82} <= codes
        ends = {"fixed": {6}, "actuated": {4, 5}, "lookahead": {4, 5}}[controller]
        assert codes & {4, 5, 6} <= ends, "why a green ended follows the controller"
    assert abs(sum(diffs) / len(diffs)) <= 2.0, diffs


@pytest.mark.sumo
def test_split_failures_are_counted_on_cycles_with_their_truth(four_arm, tmp_path):
    _, check = _run(tmp_path, four_arm, "fixed")
    assert 0 <= check["split_failures"] <= check["cycles"]
    assert check["split_failure_rate_truth"] is not None
    for row in check["phases"].values():
        assert row["split_failure_rate"] is None or 0 <= row["split_failure_rate"] <= 1


@pytest.mark.sumo
def test_simulate_writes_a_log_and_its_map(tmp_path, capsys):
    log = tmp_path / "ring.csv"
    argv = ["simulate", "--group", "80/20", "--controller", "actuated", "--sensor", "truth"]
    assert main([*argv, "--duration", "120", "--hires-log", str(log), "--json"]) == 0
    capsys.readouterr()
    assert (tmp_path / "ring.nema.json").is_file()
    assert main(["atspm", str(log), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["options"]["travel_s"] > 0  # from the map: distance over the speed limit
    assert set(doc["phases"]) == {"2", "4", "6", "8"}
    check = doc["cross_check"]  # SUMO's truth rides in the map beside a simulated log
    assert check["aog_truth"] is not None and set(check["phases"]) == {"2", "4", "6", "8"}


@pytest.mark.parametrize(
    ("make", "extra", "match"),
    [
        pytest.param(None, [], "expected a hi-res event log", id="missing-log"),
        pytest.param(
            "TimeStamp,DeviceId,EventId,Parameter\n2026-01-05 07:00:00.0,1,1,2\n",
            [],
            "detector configuration",
            id="no-detector-config",
        ),
        pytest.param("a,b\n1,2\n", [], "expected the columns", id="bad-columns"),
        pytest.param(
            "TimeStamp,DeviceId,EventId,Parameter\n2026-01-05 07:00:00.0,1,1,2\n",
            ["--bin", "0"],
            "--bin",
            id="bad-bin",
        ),
    ],
)
def test_bad_input_is_one_line(tmp_path, capsys, make, extra, match):
    log = tmp_path / "log.csv"
    if make is not None:
        log.write_text(make)
    assert main(["atspm", str(log), *extra]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("signalsight: error:"), err
    assert match in err[0]


def test_a_log_without_atspm_says_how_to_install(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "atspm", None)
    log = tmp_path / "log.csv"
    pd.DataFrame(
        [["2026-01-05 07:00:00.0", 1, 1, 2]],
        columns=["TimeStamp", "DeviceId", "EventId", "Parameter"],
    ).to_csv(log, index=False)
    assert main(["atspm", str(log)]) == 2
    assert "signalsight[atspm]" in capsys.readouterr().err
