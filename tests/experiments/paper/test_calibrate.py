"""The calibrate experiment: CSV input and its errors, --qmax choices, figures, the cache."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from signalsight.cli.calibrate import calibrate_command
from signalsight.experiments.paper import calibrate
from signalsight.experiments.paper.calibrate import (
    CalibrationRecord,
    QmaxChoice,
    calibration_cache_key,
    fit_csv,
    load_observations_csv,
    resolve_qmax,
    write_figures,
)
from signalsight.sim.calibration import SweepSettings
from signalsight.traffic.greenshields import fit_greenshields

GOOD_ROWS = (
    "51.4286,50\n37.5,19.0476\n30,14.2857\n15,9.5238\n"  # on v = 60 (1 - k / 140), k = 1000 / s
)


def make_csv(tmp_path: Path, text: str, name: str = "obs.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "density"),
    [
        pytest.param("speed_kmh,spacing_m\n" + GOOD_ROWS, [20.0, 52.5, 70.0, 105.0], id="spacing"),
        pytest.param("speed_kmh,density_veh_km\n60,20\n30,70\n", [20.0, 70.0], id="density"),
        pytest.param(" speed_kmh , spacing_m ,note\n60,50,a\n\n30,14.286,b\n", [20.0, 70.0],
                     id="spaces-blank-line-extra-column"),
    ],
)  # fmt: skip
def test_csv_loads(tmp_path: Path, text: str, density: list[float]) -> None:
    observations = load_observations_csv(make_csv(tmp_path, text))
    assert_allclose(observations.density_veh_km, density, rtol=1e-4)


def test_csv_fit_recovers_the_line(tmp_path: Path) -> None:
    _, fit = fit_csv(make_csv(tmp_path, "speed_kmh,spacing_m\n" + GOOD_ROWS))
    assert_allclose([fit.v_f_kmh, fit.k_j_veh_km, fit.q_max_veh_h], [60.0, 140.0, 2100.0],
                    rtol=1e-3)  # fmt: skip


@pytest.mark.parametrize(
    ("text", "match"),
    [
        pytest.param("", "the file is empty", id="empty-file"),
        pytest.param("\n  \n", "the file is empty", id="blank-file"),
        pytest.param("speed_kmh\n60\n", r"missing column\(s\) spacing_m or density_veh_km",
                     id="no-distance-column"),
        pytest.param("speed,spacing_m\n60,50\n", r"missing column\(s\) speed_kmh",
                     id="no-speed-column"),
        pytest.param("speed_kmh,spacing_m\n60,50\nfast,20\n",
                     "finite number in column 'speed_kmh' on line 3, got 'fast'", id="non-numeric"),
        pytest.param("speed_kmh,spacing_m\n60,50\n30,\n",
                     "finite number in column 'spacing_m' on line 3, got ''", id="missing-value"),
        pytest.param("speed_kmh,spacing_m\n60,50\n-5,20\n",
                     "expected speeds >= 0 km/h, got -5 on line 3", id="negative-speed"),
        pytest.param("speed_kmh,spacing_m\n60,50\n30,0\n", "expected spacing_m > 0, got 0",
                     id="zero-spacing"),
        pytest.param("speed_kmh,spacing_m\n", "at least 2 points, got 0", id="header-only"),
        pytest.param("speed_kmh,spacing_m\n60,50\n", "at least 2 points, got 1",
                     id="fewer-points-than-parameters"),
        pytest.param("speed_kmh,density_veh_km\n60,30\n50,30\n40,30\n",
                     "fit impossible.*all 3 at 30 veh/km", id="single-density"),
        pytest.param("speed_kmh,density_veh_km\n20,20\n40,40\n60,60\n", "non-physical fit",
                     id="speed-rising-non-physical"),
    ],
)  # fmt: skip
def test_csv_errors(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        fit_csv(make_csv(tmp_path, text))


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="expected an existing CSV file"):
        load_observations_csv(tmp_path / "nope.csv")


@pytest.mark.parametrize(
    ("spec", "expected", "source"),
    [
        pytest.param("paper", 1679.0, "paper", id="paper"),
        pytest.param(" Paper ", 1679.0, "paper", id="paper-any-case"),
        pytest.param("1800", 1800.0, "given", id="number"),
        pytest.param("2186.5", 2186.5, "given", id="decimal"),
        pytest.param("abc", "--qmax expects paper, calibrated or a positive number in veh/h, "
                     "got 'abc'", None, id="word"),
        pytest.param("0", "got '0'", None, id="zero"),
        pytest.param("-1679", "got '-1679'", None, id="negative"),
        pytest.param("nan", "got 'nan'", None, id="nan"),
        pytest.param("", "got ''", None, id="empty"),
    ],
)  # fmt: skip
def test_resolve_qmax(spec: str, expected: float | str, source: str | None) -> None:
    if source is None:
        with pytest.raises(ValueError, match=str(expected)):
            resolve_qmax(spec)
        return
    choice = resolve_qmax(spec)
    assert choice.qmax_veh_h == expected
    assert choice.source.startswith(source)


def make_record(key: str, q_max_veh_h: float = 2190.0) -> CalibrationRecord:
    fit = fit_greenshields([60.0, 30.0, 0.5], [4.0, 62.0, 123.0])
    fit = type(fit)(**(fit.to_dict() | {"q_max_veh_h": q_max_veh_h}))
    return CalibrationRecord(
        key=key,
        fit=fit,
        seed=0,
        settings={},
        loop_length_m=3050.0,
        wall_s=1.0,
        command="test",
        versions={},
        created_utc="now",
    )


def test_resolve_calibrated_reads_the_cache_without_sumo(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(calibrate.CACHE_ENV, str(tmp_path))
    key = calibration_cache_key(SweepSettings(), 0)
    calibrate._write_cache(calibrate.cache_file_path(), make_record(key))

    def no_sumo(*args: object, **kwargs: object) -> None:
        raise AssertionError("the sweep ran although the cache holds the result")

    monkeypatch.setattr("signalsight.sim.calibration.run_calibration_sweep", no_sumo)
    choice = resolve_qmax("calibrated")
    assert choice == QmaxChoice(2190.0, choice.source)
    assert "calibrated" in choice.source and key in choice.source
    assert calibrate.calibrated_qmax() == 2190.0


@pytest.mark.parametrize(
    ("change", "same"),
    [
        pytest.param({}, True, id="same-settings"),
        pytest.param({"seed": 1}, False, id="other-seed"),
        pytest.param({"duration_s": 60.0}, False, id="other-duration"),
    ],
)
def test_cache_key(change: dict[str, float], same: bool) -> None:
    seed = int(change.pop("seed", 0))
    key = calibration_cache_key(SweepSettings(**change), seed)  # type: ignore[arg-type]
    assert (key == calibration_cache_key(SweepSettings(), 0)) is same


def test_unreadable_cache_is_ignored(tmp_path: Path) -> None:
    path = make_csv(tmp_path, "{not json", "calibration.json")
    record = make_record("k1")
    calibrate._write_cache(path, record)
    assert json.loads(path.read_text())["entries"]["k1"]["fit"]["q_max_veh_h"] == 2190.0


def test_figures_are_written(tmp_path: Path) -> None:
    observations = load_observations_csv(make_csv(tmp_path, "speed_kmh,spacing_m\n" + GOOD_ROWS))
    fit = fit_greenshields(observations.speed_kmh, observations.density_veh_km)
    paths = write_figures(observations, fit, tmp_path / "figs")
    assert [p.name for p in paths] == ["speed_density.png", "flow_density.png"]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_command_csv_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(0)
    density = rng.uniform(5, 130, 300)
    speed = 60 * (1 - density / 140) + rng.normal(0, 1, 300)
    rows = "\n".join(f"{v:.3f},{k:.3f}" for v, k in zip(speed, density, strict=True))
    path = make_csv(tmp_path, "speed_kmh,density_veh_km\n" + rows + "\n")
    calibrate_command(csv_file=path, out=tmp_path / "out", json_output=True)
    payload = json.loads(capsys.readouterr().out)
    for name in ("v_f_kmh", "k_j_veh_km", "k_c_veh_km", "q_max_veh_h", "r2", "n_points"):
        assert name in payload
    assert payload["n_points"] == 300
    assert_allclose(payload["q_max_veh_h"], 2100, rtol=0.03)
    assert (tmp_path / "out" / "flow_density.png").is_file()


def test_command_rejects_sweep_options_with_csv(tmp_path: Path) -> None:
    path = make_csv(tmp_path, "speed_kmh,spacing_m\n" + GOOD_ROWS)
    with pytest.raises(ValueError, match="--amounts and --duration set the SUMO sweep"):
        calibrate_command(csv_file=path, out=tmp_path, amounts="10,20")
