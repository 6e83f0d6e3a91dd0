"""RESCO's own fixed-time and max-pressure baselines, re-run the way its code runs them.

A check on our ``--metric resco-delay`` and on what moves RESCO's figures, independent of
signalsight's controllers. It re-implements, for cologne1 and ingolstadt1, what RESCO's
environment (Pi-Star-Lab/RESCO at fc65e91: ``multi_signal.py``, ``traffic_signal.py``,
``agents/maxpressure.py``, ``states.mplight``, ``config/signal_config.py``,
``config/map_config.py``) does:

- ``fixed``: the scenario's own program, untouched (RESCO's FIXED rows);
- ``max-pressure``: the program's green phases (no ``y``, some ``g``) with a 3 s yellow made for
  each change; every 10 s the phase whose two movements (RESCO's ``phase_pairs`` over its hand-made
  ``lane_sets``) hold most queued vehicles is chosen (``numpy.argmax``: ties to the first); a lane's
  queue counts the vehicles within 200 m of the light that have waited since they came in view;
- SUMO run with ``--time-to-teleport -1`` and ``--tripinfo-output.write-unfinished``, step 1 s;
- RESCO's delay (``utils/readXML.py``): the mean of ``timeLoss + departDelay`` over the tripinfo
  records, plus, for each route vehicle due after the last inserted one, ``end - depart``.

Both delays are printed per run: RESCO's rule and ours (:func:`signalsight.sim.trips.trip_metrics`,
its ``resco_delay_s``), which should agree. It runs on whatever SUMO is importable: libsumo, or an
older SUMO through TraCI (``SIGNALSIGHT_SUMO_API=traci`` with that SUMO's ``traci`` and ``sumo``
packages first on ``PYTHONPATH``) — RESCO's figures came from a SUMO of 2021 (1.9):

    python benchmarks/resco_reference.py --net cologne1=PATH/cologne1.sumocfg \\
        --net ingolstadt1=../shared/scenarios/ingolstadt1/ingolstadt1.sumocfg --seeds 10
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

# RESCO's config/signal_config.py for the two single junctions: movement -> inbound lanes, and the
# pairs of movements (indices into that order) of each green phase
MOVEMENTS = ("S-W", "S-S", "S-E", "W-N", "W-W", "W-S", "N-E", "N-N", "N-W", "E-S", "E-E", "E-N")
CONFIGS: dict[str, dict[str, Any]] = {
    "cologne1": {
        "pairs": [[1, 7], [2, 8], [4, 10], [5, 11]],
        "lanes": {
            "S-W": ["27115123#3_0"],
            "S-S": ["27115123#3_1", "27115123#3_0"],
            "S-E": ["27115123#3_1"],
            "W-N": ["-32038056#3_0"],
            "W-W": ["-32038056#3_0", "-32038056#3_1"],
            "W-S": ["-32038056#3_1"],
            "N-E": ["23429231#1_0"],
            "N-N": ["23429231#1_0", "23429231#1_1"],
            "N-W": ["23429231#1_1"],
            "E-S": ["28198821#3_0"],
            "E-E": ["28198821#3_1", "28198821#3_0"],
            "E-N": ["28198821#3_1"],
        },
    },
    "ingolstadt1": {
        "pairs": [[1, 7], [7, 8], [9, 11]],
        "lanes": {
            "S-W": ["104010354_1"],
            "S-S": ["104010354_1", "104010354_2"],
            "S-E": [],
            "W-N": ["201963537#1_3"],
            "W-W": [],
            "W-S": [],
            "N-E": [],
            "N-N": ["201963537#1_1", "201963537#1_2"],
            "N-W": [],
            "E-S": ["164051413_1"],
            "E-E": [],
            "E-N": ["164051413_2"],
        },
    },
}
STEP_S, YELLOW_S, MAX_DISTANCE_M = 10, 3, 200.0


def _greens_and_yellows(traci: Any, tl: str) -> tuple[list[Any], dict[tuple[int, int], int]]:
    """RESCO's traffic_signal.create_yellows: the green phases, then a yellow for each change."""
    logic = traci.trafficlight.getAllProgramLogics(tl)[0]
    greens = [p for p in logic.getPhases() if "y" not in p.state and "g" in p.state.lower()]
    phases, yellow = list(greens), {}
    for i, a in enumerate(greens):
        for j, b in enumerate(greens):
            if i == j:
                continue
            state = "".join(
                "y" if x in "Gg" and y in "rs" else x for x, y in zip(a.state, b.state, strict=True)
            )
            if "y" in state:
                phases.append(traci.trafficlight.Phase(YELLOW_S, state))
                yellow[(i, j)] = len(phases) - 1
    logic.type = 0
    logic.phases = phases
    traci.trafficlight.setProgramLogic(tl, logic)
    return greens, yellow


def _max_pressure(traci: Any, tl: str, name: str, end_s: float) -> None:
    cfg = CONFIGS[name]
    _, yellow = _greens_and_yellows(traci, tl)
    lanes = list(dict.fromkeys(lane for m in MOVEMENTS for lane in cfg["lanes"][m]))
    waited: dict[str, float] = {}

    def queues() -> dict[str, int]:  # Signal.observe: vehicles that waited, within 200 m
        out = {}
        for lane in lanes:
            n = 0
            for v in traci.lane.getLastStepVehicleIDs(lane):
                nxt = traci.vehicle.getNextTLS(v)
                if not nxt or nxt[0][2] > MAX_DISTANCE_M:
                    continue
                if v in waited:
                    waited[v] += STEP_S
                elif traci.vehicle.getWaitingTime(v) > 0:
                    waited[v] = traci.vehicle.getWaitingTime(v)
                n += waited.get(v, 0.0) > 0
            out[lane] = n
        return out

    q = queues()
    while traci.simulation.getTime() < end_s:
        per = [sum(q[lane] for lane in cfg["lanes"][m]) for m in MOVEMENTS]
        press = [per[a] + per[b] for a, b in cfg["pairs"]]
        act = max(range(len(press)), key=lambda k: (press[k], -k))  # argmax, ties to the first
        now = traci.trafficlight.getPhase(tl)
        if now != act and (now, act) in yellow:
            traci.trafficlight.setPhase(tl, yellow[(now, act)])
        for _ in range(YELLOW_S):
            traci.simulationStep()
        traci.trafficlight.setPhase(tl, act)
        for _ in range(STEP_S - YELLOW_S):
            traci.simulationStep()
        q = queues()


def resco_delay(tripinfo: Path, routes: list[Path], end_s: float) -> tuple[float, int]:
    """RESCO's readXML rule: tripinfo's timeLoss + departDelay, plus ``end - depart`` for every
    route vehicle due after the last one inserted (by its scheduled departure)."""
    total, n, last_t, last_id = 0.0, 0, -math.inf, None
    for el in ET.parse(tripinfo).getroot():
        if el.tag != "tripinfo":
            continue
        n += 1
        total += float(el.get("timeLoss", 0)) + float(el.get("departDelay", 0))
        if float(el.get("depart", -1)) > last_t:
            last_t, last_id = float(el.get("depart", -1)), el.get("id")
    scheduled = {}
    for path in routes:
        for el in ET.parse(path).getroot():
            if el.tag in ("vehicle", "trip") and el.get("depart") is not None:
                scheduled[el.get("id")] = float(el.get("depart", 0))
    cut = scheduled.get(last_id, math.inf)
    never = [t for t in scheduled.values() if t > cut]
    return (total + sum(end_s - t for t in never)) / max(n + len(never), 1), len(never)


def run_one(sumocfg: Path, name: str, controller: str, seed: int) -> dict[str, Any]:
    from signalsight.sim.netscenario import load_sumocfg
    from signalsight.sim.network import sumo_binary
    from signalsight.sim.sumo import import_libsumo
    from signalsight.sim.trips import trip_metrics

    traci = import_libsumo()  # or TraCI, under SIGNALSIGHT_SUMO_API=traci
    scenario = load_sumocfg(sumocfg)
    with tempfile.TemporaryDirectory(prefix="resco-ref-") as tmp:
        out = Path(tmp) / "tripinfo.xml"
        args = [
            sumo_binary("sumo"),
            "-c",
            str(sumocfg),
            "--seed",
            str(seed),
            "--time-to-teleport",
            "-1",
        ]
        args += ["--tripinfo-output", str(out), "--tripinfo-output.write-unfinished", "true"]
        args += ["--no-step-log", "true", "--no-warnings", "true"]
        started = time.perf_counter()
        traci.start(args)
        tl = traci.trafficlight.getIDList()[0]
        if controller == "max-pressure":
            _max_pressure(traci, tl, name, scenario.end_s)
        while traci.simulation.getTime() < scenario.end_s:
            traci.simulationStep()
        version = traci.getVersion()[1]
        traci.close()
        theirs, never = resco_delay(out, list(scenario.route_files), scenario.end_s)
        ours = trip_metrics(out, measured_from_s=scenario.begin_s, end_s=scenario.end_s,
                            stop_line_passes=0)  # fmt: skip
        return {
            "scenario": name,
            "controller": controller,
            "seed": seed,
            "resco_rule_s": theirs,
            "never_inserted": never,
            "ours_resco_delay_s": ours.resco_delay_s,
            "sumo": str(version),
            "wall_s": time.perf_counter() - started,
        }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--net", action="append", required=True, help="NAME=SUMOCFG (cologne1, ...)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--json", type=Path, help="write the runs here")
    a = ap.parse_args(argv)
    runs = []
    for item in a.net:
        name, _, path = item.partition("=")
        if name not in CONFIGS or not Path(path).is_file():
            ap.error(
                f"--net expects NAME=SUMOCFG with NAME one of {', '.join(CONFIGS)}, got {item!r}"
            )
        for controller in ("fixed", "max-pressure"):
            for seed in range(a.seeds):
                r = run_one(Path(path), name, controller, seed)
                runs.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
    print("| junction | controller | SUMO | seeds | RESCO's rule (s) | ours, resco_delay_s (s) |")
    print("|---|---|---|---:|---:|---:|")
    keys = sorted({(r["scenario"], r["controller"]) for r in runs})
    for name, controller in keys:
        rs = [r for r in runs if (r["scenario"], r["controller"]) == (name, controller)]
        theirs = statistics.mean(r["resco_rule_s"] for r in rs)
        ours = statistics.mean(r["ours_resco_delay_s"] for r in rs)
        print(
            f"| {name} | {controller} | {rs[0]['sumo']} | {len(rs)} | {theirs:.2f} | {ours:.2f} |"
        )
    if a.json:
        a.json.write_text(json.dumps({"command": sys.argv, "runs": runs}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
