"""``signalsight reproduce`` as a library call: its options checked and turned into a
:func:`~signalsight.experiments.reproduce.reproduce` run, the outputs written, the vision runs'
costs summed."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.experiments.reproduce import Job, Reproduction
from signalsight.sim.run_types import SENSORS

__all__ = ["ReproduceOptions", "ReproduceRun", "reproduce_from_options", "vision_cost_line"]

SENSOR_CHOICES = ("both", "truth", "vision")


@dataclass(frozen=True)
class ReproduceOptions:
    """The ``reproduce`` options, as given on the command line."""

    out: Path | None = None
    qmax: str = "paper"
    duration: float = 900.0
    seed: int = 0
    formula: str = "paper"
    experiment: list[int] | None = None
    jobs: int = 0
    sensor: str = "both"
    backend: str = "bundled"
    detector_option: list[str] | None = None
    condition: str = "day"
    video: Path | None = None
    controllers: str = ""
    drivers: str = "paper"
    ours: str = "lookahead"


@dataclass(frozen=True)
class ReproduceRun:
    """The reproduction, the extra controllers it ran and the files it wrote."""

    rep: Reproduction
    extra: tuple[str, ...]
    written: list[Path]


def reproduce_from_options(
    o: ReproduceOptions, progress: Callable[[int, int, Job | None], None] | None = None
) -> ReproduceRun:
    """Check the options, run the paper's experiments, write ``--out`` and ``--video``.

    ``progress(done, total, job)`` after each run, and ``(0, 0, None)`` once the options are
    checked and the runs start.

    Raises:
        ValueError: a bad option (the message names it).
    """
    from signalsight.experiments.parsing import vision_config
    from signalsight.experiments.qmax import resolve_qmax
    from signalsight.experiments.reproduce import reproduce, write_outputs, write_timelines
    from signalsight.sim.controllers import get_controller
    from signalsight.sim.runner import RunConfig

    experiments = tuple(o.experiment or (1, 2))
    for e in experiments:
        if e not in (1, 2):
            raise ValueError(f"--experiment must be 1 or 2, got {e}")
    if o.jobs < 0:
        raise ValueError(f"--jobs must be >= 0, got {o.jobs}")
    if o.sensor not in SENSOR_CHOICES:
        raise ValueError(f"--sensor must be 'both', 'truth' or 'vision', got {o.sensor!r}")
    qmax = resolve_qmax(o.qmax)
    extra = tuple(c.strip() for c in o.controllers.split(",") if c.strip())
    for name in extra:
        get_controller(name)
    ours = None if o.ours == "none" else get_controller(o.ours).name
    base = RunConfig(
        duration_s=o.duration,
        seed=o.seed,
        qmax_veh_h=qmax.qmax_veh_h,
        qmax_source=qmax.source,
        formula=o.formula,
        vision=vision_config(o.backend, o.detector_option, o.condition),
        video_dir=None if o.video is None else str(o.video),
        drivers=o.drivers,
    )
    if progress is not None:
        progress(0, 0, None)
    rep = reproduce(
        base=base,
        experiments=experiments,
        workers=o.jobs,
        progress=progress,
        sensors=SENSORS if o.sensor == "both" else (o.sensor,),
        controllers=extra,
        ours=ours,
    )
    written = [] if o.out is None else write_outputs(rep, o.out)
    if o.video is not None:
        written.extend(write_timelines(rep, o.video))
    return ReproduceRun(rep, extra, written)


def vision_cost_line(rows: list[dict[str, Any]]) -> str | None:
    """Where the vision runs' time went, summed over runs (each run is one process); ``None``
    without vision runs."""
    runs = {id(r["vision"]): r["vision"] for r in rows if r.get("vision")}
    if not runs:
        return None
    total: dict[str, float] = {}
    for v in runs.values():
        for key, value in v["timings_s"].items():
            total[key] = total.get(key, 0.0) + float(value)
    busy = sum(v for k, v in total.items() if k.endswith("_s"))
    parts = ", ".join(
        f"{k.removesuffix('_s').replace('_', '+')} {v:.0f} s ({100 * v / busy:.0f}%)"
        for k, v in total.items()
        if k.endswith("_s") and busy > 0
    )
    frames = int(total.get("frames", 0))
    return f"vision runs: {frames} camera frames; CPU time {busy:.0f} s: {parts}"
