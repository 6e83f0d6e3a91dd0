"""Bring-your-own-junction scenarios: sumocfg reading and the routes' demand per lane."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from signalsight.sim.netscenario import NetScenario, _depart_times, load_sumocfg


@pytest.mark.parametrize(
    ("xml", "expected"),
    [
        pytest.param('<vehicle depart="12.5"/>', [12.5], id="vehicle"),
        pytest.param('<trip depart="triggered"/>', [], id="triggered"),
        pytest.param(
            '<flow begin="0" end="100" number="4"/>', [12.5, 37.5, 62.5, 87.5], id="number"
        ),
        pytest.param('<flow begin="0" end="3600" vehsPerHour="2"/>', [900.0, 2700.0], id="rate"),
        pytest.param('<flow begin="0" end="100" period="exp(0.02)"/>', [25.0, 75.0], id="poisson"),
        pytest.param('<flow begin="0" end="100" period="50"/>', [25.0, 75.0], id="period"),
    ],
)
def test_depart_times(xml, expected):
    assert _depart_times(ET.fromstring(xml), 3600.0) == pytest.approx(expected)


def test_sumocfg_paths_are_relative_to_the_file_and_periods_override(tmp_path):
    (tmp_path / "x.net.xml").write_text("<net/>")
    (tmp_path / "x.rou.xml").write_text("<routes/>")
    cfg = tmp_path / "x.sumocfg"
    cfg.write_text(
        '<configuration><input><net-file value="x.net.xml"/><route-files value="x.rou.xml"/>'
        '</input><time><begin value="100"/><end value="700"/></time></configuration>'
    )
    s = load_sumocfg(cfg)
    assert (s.begin_s, s.end_s, s.name) == (100.0, 700.0, "x")
    assert s.net_file == tmp_path / "x.net.xml"
    assert load_sumocfg(cfg, end_s=300.0, warmup_s=50.0).measured_from_s == 150.0
    assert s.check() is s


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"begin_s": 10.0, "end_s": 10.0}, "--begin must be before", id="empty"),
        pytest.param({"warmup_s": 5000.0}, "--warmup", id="warmup-too-long"),
        pytest.param({"end_s": float("nan")}, "finite", id="nan-end"),
    ],
)
def test_net_scenario_rejects_bad_periods(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        NetScenario(tmp_path / "x.net.xml", **kwargs)


def test_net_scenario_check_names_the_bad_file(tmp_path):
    with pytest.raises(ValueError, match=r"network .* does not exist"):
        NetScenario(tmp_path / "none.net.xml", (tmp_path / "r.rou.xml",)).check()
    (tmp_path / "n.net.xml").write_text("<routes/>")
    with pytest.raises(ValueError, match=r"not a SUMO \.net\.xml"):
        NetScenario(tmp_path / "n.net.xml", (tmp_path / "r.rou.xml",)).check()
