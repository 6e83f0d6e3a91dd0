"""One run of a comparison as a task: what it runs, its key, its result row, and the store.

A task is plain data (it is pickled to Dask workers). Its key hashes everything its result
depends on — the scenario (with the content of its files), the controller and its parameters, the
seed, the sensor and camera options, the run length, the package version, a hash of the package's
source, SUMO's versions and (through the cameras) the bundled model's hash — so a sweep rerun
with the same ``--out`` skips what it already has, and a rerun after any change to the code runs
again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import tempfile
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from signalsight import __version__
from signalsight.experiments.compare.scenarios import ScenarioSpec
from signalsight.sim.metrics import metric_key
from signalsight.sim.run_types import SensorKind

__all__ = ["BEST_FIXED", "Store", "Task", "metric_of", "run_task"]

BEST_FIXED = "best-fixed"  # the fixed controller with the greens tuning found


@dataclass(frozen=True)
class Task:
    """One simulation.

    Attributes:
        spec: the scenario.
        controller: a registry name, or ``best-fixed``.
        seed: SUMO's seed (and the rings' placement phase).
        sensor: ``truth`` or ``vision``.
        options: controller options as pairs (tuned parameters).
        greens_s: the fixed plan (``best-fixed`` and tuning candidates).
        duration_s: the rings' simulated time.
        phase: ``tune`` or ``eval`` (for reports only; not part of the key).
        vision: :class:`~signalsight.vision.sensor.VisionConfig` fields as pairs (condition,
            miss_rate, latency_s, ...), for vision runs.
        atspm: write the run's hi-res log and put its ATSPM measures (arrivals on green, split
            failures, by the ``atspm`` package) and SUMO's truth of them in the row.
        hires_dir: keep that log here (``<scenario>_<controller>_seed<k>.csv``, with its map);
            ``None``: in a temporary folder. Not part of the key: where a log goes does not
            change the run.
        rules: the run's rule set (:mod:`signalsight.sim.rulesets`): ``paper`` or ``resco``.
    """

    spec: ScenarioSpec
    controller: str
    seed: int
    sensor: str = "truth"
    options: tuple[tuple[str, Any], ...] = ()
    greens_s: tuple[float, ...] | None = None
    duration_s: float = 900.0
    phase: str = "eval"
    vision: tuple[tuple[str, Any], ...] = ()
    atspm: bool = False
    hires_dir: str | None = None
    rules: str = "paper"

    def key(self) -> str:
        from signalsight.provenance import build_identity

        body = {
            "scenario": self.spec.key(),
            "controller": self.controller,
            "seed": self.seed,
            "sensor": self.sensor,
            "options": [list(p) for p in self.options],
            "greens_s": None if self.greens_s is None else list(self.greens_s),
            "duration_s": self.duration_s if self.spec.is_ring else None,
            "version": __version__,
            # what made the row: the code (a hash of the source), SUMO, the detector model
            "build": build_identity(vision=self.sensor == SensorKind.VISION),
        }
        if self.vision and self.sensor == SensorKind.VISION:
            body["vision"] = [list(p) for p in self.vision]
        if self.atspm:
            body["atspm"] = True
        if self.rules != "paper":
            body["rules"] = self.rules
        text = json.dumps(body, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def describe(self) -> str:
        return f"{self.spec.name} / {self.controller} / seed {self.seed}"


#: ``--metric`` names that stand for a row key
def metric_of(row: dict[str, Any], metric: str | None) -> float:
    """The headline metric of a row: on the rings SUMO's time loss per junction pass, elsewhere
    the mean time loss per vehicle (``metric`` picks another key, or an alias of
    :data:`signalsight.sim.metrics.METRIC_ALIASES`:
    ``resco-delay`` is RESCO's average trip delay)."""
    key = metric_key(metric) or (
        "sumo_time_loss_per_pass_s" if row.get("kind") == "ring" else "mean_time_loss_s"
    )
    value = row.get(key)
    if not isinstance(value, (int, float)):
        raise ValueError(
            f"run rows have no numeric {key!r}: expected a metric such as "
            "mean_time_loss_s, sumo_time_loss_per_pass_s, mean_stops, resco-delay (nets)"
        )
    return float(value)


def _summary(row: dict[str, Any], kind: str) -> dict[str, Any]:
    """The fields a comparison keeps of a run row (the per-frame vision details are dropped)."""
    keep = {k: v for k, v in row.items() if k not in ("vision", "junction", "config")}
    keep["kind"] = kind
    vision = row.get("vision")
    if isinstance(vision, dict) and vision.get("approach_errors"):
        keep["approach_errors"] = vision["approach_errors"]
    if kind == "ring":
        keep["mean_stops"] = row["stops_per_pass"]
        keep["mean_waiting_time_s"] = row["waiting_time_per_pass_s"]
        keep["throughput_veh_h"] = row["passes"] / row["duration_s"] * 3600.0
    return keep


def run_task(task: Task) -> dict[str, Any]:
    """Run one task; a failure comes back as ``{"error": ...}``, never as an exception."""
    try:
        return _run(task)
    except Exception as exc:  # one failed run must not stop the sweep
        return {
            "error": f"{type(exc).__name__}: {exc}",
            "trace": traceback.format_exc(limit=3),
        }


@functools.cache
def _ring_network() -> Any:
    """The two-ring map, built once per process (it is the same for every ring run)."""
    from signalsight.sim.network import build_two_ring_network

    return build_two_ring_network(Path(tempfile.mkdtemp(prefix="signalsight-rings-")))


def _run(task: Task) -> dict[str, Any]:
    from signalsight.experiments.commands.simulate import DEFAULT_NET_QMAX_VEH_H, net_row
    from signalsight.experiments.paper.reproduce import row_for
    from signalsight.sim.runner import RunConfig, run
    from signalsight.vision.sensor import VisionConfig

    with tempfile.TemporaryDirectory(prefix="signalsight-compare-") as tmp:
        scenario = task.spec.build(Path(tmp) / "scenario")
        group = task.spec.paper_group
        controller = "fixed" if task.controller == BEST_FIXED else task.controller
        greens = task.greens_s
        if greens is None and group is not None:
            greens = group.fixed_greens_s
        config = RunConfig(
            controller=controller,
            duration_s=task.duration_s,
            seed=task.seed,
            fixed_greens_s=greens,
            qmax_veh_h=1679.0 if task.spec.is_ring else DEFAULT_NET_QMAX_VEH_H,
            qmax_source="paper" if task.spec.is_ring else "default",
            sensor=task.sensor,
            vision=VisionConfig(**dict(task.vision)),
            drivers=task.spec.drivers,
            controller_options=task.options,
            hires_log=_hires_path(task, Path(tmp)) if task.atspm or task.hires_dir else None,
            rule_set=task.rules,
        )
        network = _ring_network() if task.spec.is_ring else None
        result = run(scenario, config, network=network, workdir=Path(tmp) / "run")
        if task.spec.is_ring:
            row = _summary(row_for(group, result), "ring")
        else:
            row = _summary(net_row(result), "net")
        if task.atspm and result.hires is not None:
            row.update(atspm_row(result.hires))
        return row


def _hires_path(task: Task, tmp: Path) -> str:
    folder = Path(task.hires_dir) if task.hires_dir else tmp / "hires"
    name = "".join(c if c.isalnum() or c in "-_." else "-" for c in task.spec.name)
    return str(folder / f"{name}_{task.controller}_seed{task.seed}.csv")


def atspm_row(hires: dict[str, Any]) -> dict[str, Any]:
    """A run's ATSPM headline (by the ``atspm`` package, from its hi-res log) and SUMO's truth
    of the same: arrivals on green over every phase's advance actuations (truth: every
    vehicle's undelayed stop-line arrival), split failures over every phase's cycles (truth:
    greens that left a vehicle they found queued)."""
    from signalsight.experiments.evaluate.atspm_measures import compute, cross_check

    measured = compute(hires["log"])
    check = cross_check(measured, hires.get("truth") or {})
    return {"atspm": check}


class Store:
    """Finished runs on disk, one JSON file per task key under ``root/runs``."""

    def __init__(self, root: Path) -> None:
        self.dir = Path(root) / "runs"
        self.dir.mkdir(parents=True, exist_ok=True)

    def get(self, task: Task) -> dict[str, Any] | None:
        path = self.dir / f"{task.key()}.json"
        if not path.is_file():
            return None
        try:
            data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            return None  # a run cut by a crash is simply run again
        return data.get("row")

    def put(self, task: Task, row: dict[str, Any]) -> None:
        if "error" in row:
            return
        path = self.dir / f"{task.key()}.json"
        tmp = path.with_suffix(".tmp")
        record = {"task": asdict(task), "row": row}
        tmp.write_text(json.dumps(record, default=str) + "\n", encoding="utf-8")
        tmp.replace(path)
