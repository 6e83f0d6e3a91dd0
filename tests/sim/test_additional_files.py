"""SUMO additional files (issue 24, item 5): ``simulate --net ... --additional FILE`` and a
sumocfg's ``additional-files`` run, merged with our own files (the program of SUMO's logic, the
signal-state record) into SUMO's one ``--additional-files``; ``--additional`` beside a sumocfg adds
to the sumocfg's; a bad file is one line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest

from signalsight.cli import main
from signalsight.sim.fourarm import build_four_arm
from signalsight.sim.netscenario import (
    NetScenario,
    additional_files_args,
    load_sumocfg,
    open_net_scenario,
)
from signalsight.sim.runner import RunConfig, prepare, run, sumo_args

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    return build_four_arm(tmp_path_factory.mktemp("four_arm_additional"))


def _edge_data(folder: Path, name: str = "edges", out: str = "edgedata.xml") -> Path:
    path = folder / f"{name}.add.xml"
    path.write_text(
        f'<additional>\n    <edgeData id="{name}" file="{out}" period="30"/>\n</additional>\n',
        encoding="utf-8",
    )
    return path


def _e1(folder: Path, lane: str = "NC_0") -> Path:
    # 250 m down a 300 m arm: every vehicle on the lane crosses it before the stop line
    path = folder / "loop.add.xml"
    path.write_text(
        "<additional>\n"
        f'    <inductionLoop id="count_{lane}" lane="{lane}" pos="250" period="30" '
        'file="e1.xml"/>\n'
        "</additional>\n",
        encoding="utf-8",
    )
    return path


def _sumocfg(folder: Path, four_arm, additional: list[Path], end_s: float = 60.0) -> Path:
    cfg = folder / "with_additional.sumocfg"
    files = ",".join(str(p) for p in additional)
    cfg.write_text(
        "<configuration>\n  <input>\n"
        f'    <net-file value="{four_arm.net_file}"/>\n'
        f'    <route-files value="{four_arm.route_file}"/>\n'
        f'    <additional-files value="{files}"/>\n'
        "  </input>\n"
        f'  <time>\n    <begin value="0"/>\n    <end value="{end_s:g}"/>\n  </time>\n'
        "</configuration>\n",
        encoding="utf-8",
    )
    return cfg


def _net_argv(four_arm, *more: str, controller: str = "fixed", duration: float = 60.0):
    return [
        "simulate",
        "--net",
        str(four_arm.net_file),
        "--routes",
        str(four_arm.route_file),
        "--controller",
        controller,
        "--sensor",
        "truth",
        "--duration",
        f"{duration:g}",
        *more,
        "--json",
    ]


def _intervals(path: Path, tag: str) -> list[ET.Element]:
    assert path.is_file(), f"SUMO did not write {path}"
    return [el for el in ET.parse(path).getroot().iter(tag)]


# -- one option, merged -----------------------------------------------------------------------


def test_additional_files_args_is_one_option_with_every_file_once():
    a, b, c = Path("a.add.xml"), Path("b.add.xml"), Path("c.add.xml")
    assert additional_files_args([a, b], [c, a]) == [
        "--additional-files",
        "a.add.xml,b.add.xml,c.add.xml",
    ]
    assert additional_files_args((), ()) == []
    with pytest.raises(ValueError, match="comma"):
        additional_files_args([Path("x,y.add.xml")])


def test_the_command_line_holds_one_additional_files_with_the_users_and_ours(four_arm, tmp_path):
    user = _edge_data(tmp_path)
    scenario = replace(
        NetScenario(four_arm.net_file, (four_arm.route_file,), (user,)), end_s=60.0
    ).check()
    assert "--additional-files" not in scenario.sumo_args()
    config = RunConfig(controller="actuated", sensor="truth", qmax_veh_h=1800.0)
    prepared = prepare(scenario, config, workdir=tmp_path)
    ours = tmp_path / "program.add.xml"
    args = sumo_args(prepared, config, tmp_path, [ours])
    assert args.count("--additional-files") == 1
    files = args[args.index("--additional-files") + 1].split(",")
    assert files == [str(user), str(ours)]  # the user's first, then ours


# -- runs that write the user's outputs -------------------------------------------------------


def test_additional_edge_data_output_is_written(four_arm, tmp_path, capsys):
    add = _edge_data(tmp_path)
    rc = main(_net_argv(four_arm, "--additional", str(add)))
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert json.loads(captured.out)["vehicles_departed"] > 10
    intervals = _intervals(tmp_path / "edgedata.xml", "interval")
    assert len(intervals) == 2  # 60 s in periods of 30 s
    entered = sum(float(e.get("entered", 0)) for e in _intervals(tmp_path / "edgedata.xml", "edge"))
    assert entered > 10


def test_an_e1_detector_beside_sumos_actuated_program_counts(four_arm, tmp_path, capsys):
    # SUMO's actuated logic needs our program file: both files must reach SUMO
    add = _e1(tmp_path)
    rc = main(_net_argv(four_arm, "--additional", str(add), controller="actuated", duration=90))
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    row = json.loads(captured.out)
    assert row["guard_violations"] == 0 and row["n_cycles"] >= 1
    counted = sum(int(i.get("nVehContrib", 0)) for i in _intervals(tmp_path / "e1.xml", "interval"))
    assert counted > 5


def test_a_sumocfg_with_additional_files_runs_and_writes_them(four_arm, tmp_path):
    cfg = _sumocfg(tmp_path, four_arm, [_edge_data(tmp_path)])
    scenario = load_sumocfg(cfg)
    assert scenario.additional_files == (tmp_path / "edges.add.xml",)
    result = run(scenario, RunConfig(controller="actuated", sensor="truth", qmax_veh_h=1800.0))
    assert result.guard_violations == 0
    assert result.metrics.to_dict()["vehicles_departed"] > 10
    assert len(_intervals(tmp_path / "edgedata.xml", "interval")) == 2


def test_additional_beside_a_sumocfg_is_added_to_its_own(four_arm, tmp_path, capsys):
    own = _edge_data(tmp_path, "own", "own.xml")
    more = _e1(tmp_path)
    cfg = _sumocfg(tmp_path, four_arm, [own])
    scenario = open_net_scenario(sumocfg=cfg, additional=[more, own])
    assert scenario.additional_files == (own, more)  # the sumocfg's first, each once
    argv = ["simulate", "--sumocfg", str(cfg), "--additional", str(more)]
    argv += ["--controller", "fixed", "--sensor", "truth", "--json"]
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert _intervals(tmp_path / "own.xml", "interval")
    assert _intervals(tmp_path / "e1.xml", "interval")


def test_routes_beside_a_sumocfg_are_still_refused(four_arm):
    with pytest.raises(ValueError, match="--routes come from the sumocfg"):
        open_net_scenario(sumocfg=four_arm.sumocfg, routes=[four_arm.route_file])


# -- bad files: one line, exit status 2 -------------------------------------------------------


def _bad_file(kind: str, folder: Path, four_arm) -> tuple[Path, str]:
    """A bad additional file and what its error line must say."""
    if kind == "missing":
        return folder / "nothing.add.xml", "does not exist; expected a SUMO additional file"
    if kind == "not xml":
        path = folder / "broken.add.xml"
        path.write_text("<additional><edgeData id='x' file='x.xml'</additional>\n")
        return path, "is not XML (not well-formed"
    if kind == "wrong root":
        return four_arm.net_file, "has root <net>; expected <additional>"
    path = folder / "folder.add.xml"
    path.mkdir()
    return path, "is not a file; expected a SUMO additional file"


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("signalsight: error: ")
    return lines[0]


@pytest.mark.parametrize("kind", ["missing", "not xml", "wrong root", "a folder"])
def test_a_bad_additional_file_is_one_line_and_status_2(four_arm, tmp_path, capsys, kind):
    path, says = _bad_file(kind, tmp_path, four_arm)
    rc = main(_net_argv(four_arm, "--additional", str(path)))
    assert rc == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"additional file {path}" in line and says in line


@pytest.mark.parametrize("kind", ["not xml", "wrong root"])
def test_a_bad_additional_file_in_a_sumocfg_is_one_line_and_status_2(
    four_arm, tmp_path, capsys, kind
):
    path, says = _bad_file(kind, tmp_path, four_arm)
    cfg = _sumocfg(tmp_path, four_arm, [path])
    rc = main(["simulate", "--sumocfg", str(cfg), "--controller", "fixed", "--sensor", "truth"])
    assert rc == 2
    line = _one_error_line(capsys.readouterr().err)
    assert says in line


def test_a_sumocfg_naming_a_missing_additional_file_is_one_line(four_arm, tmp_path, capsys):
    cfg = _sumocfg(tmp_path, four_arm, [tmp_path / "gone.add.xml"])
    rc = main(["simulate", "--sumocfg", str(cfg), "--controller", "fixed", "--sensor", "truth"])
    assert rc == 2
    assert "points at a missing file" in _one_error_line(capsys.readouterr().err)


def test_an_additional_file_sumo_refuses_is_one_line_and_the_next_run_works(
    four_arm, tmp_path, capsys
):
    add = _e1(tmp_path, lane="no_such_lane_0")
    rc = main(_net_argv(four_arm, "--additional", str(add)))
    assert rc == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "signalsight: error: SUMO did not start" in err
    # libsumo is usable again in the same process
    rc = main(_net_argv(four_arm, duration=20))
    assert rc == 0, capsys.readouterr().err
