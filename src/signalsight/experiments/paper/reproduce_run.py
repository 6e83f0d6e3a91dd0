"""``signalsight reproduce`` as a library call: its options checked and turned into a
:func:`~signalsight.experiments.paper.reproduce.reproduce` run, the outputs written, the vision
runs'
costs summed."""

from __future__ import annotations

import errno
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.reproduce import Progress, Reproduction, RunCache
from signalsight.sim.run_types import SENSORS

__all__ = [
    "MIN_FREE_MB",
    "ReproduceOptions",
    "ReproduceRun",
    "check_out_dir",
    "reproduce_from_options",
    "vision_cost_line",
]

MIN_FREE_MB = 50  # results, figures and the kept runs of a reproduction take a few MB

SENSOR_CHOICES = ("both", "truth", "vision")


@dataclass(frozen=True)
class ReproduceOptions:
    """The ``reproduce`` options (the command line's, parsed)."""

    out: Path | None = None
    qmax: str = "paper"
    duration: float = 900.0
    seed: int = 0
    formula: str = "paper"
    experiment: list[int] | None = None
    jobs: int = 0
    sensor: str = "both"
    backend: str = "bundled"
    detector_option: tuple[tuple[str, Any], ...] = ()
    condition: str = "day"
    video: Path | None = None
    controllers: tuple[str, ...] = ()
    drivers: str = "paper"
    ours: str = "lookahead"


@dataclass(frozen=True)
class ReproduceRun:
    """The reproduction, the extra controllers it ran and the files it wrote."""

    rep: Reproduction
    extra: tuple[str, ...]
    written: list[Path]


def reproduce_from_options(o: ReproduceOptions, progress: Progress | None = None) -> ReproduceRun:
    """Check the options, run the paper's experiments, write ``--out`` and ``--video``.

    With ``--out DIR`` every finished run is kept in ``DIR/runs/``: the same command run again
    (after an interrupt, say) reads them back instead of running them.

    Raises:
        ValueError: a bad option (the message names it).
    """
    from signalsight.experiments.detectors import vision_config
    from signalsight.experiments.paper.qmax import resolve_qmax
    from signalsight.experiments.paper.reproduce import reproduce, write_outputs, write_timelines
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
    extra = tuple(o.controllers)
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
    cache = None
    if o.out is not None:
        check_out_dir(o.out, "--out")
        cache = RunCache(o.out / "runs")
    if o.video is not None:
        check_out_dir(o.video, "--video")
    rep = reproduce(
        base=base,
        experiments=experiments,
        workers=o.jobs,
        progress=progress,
        sensors=SENSORS if o.sensor == "both" else (o.sensor,),
        controllers=extra,
        ours=ours,
        cache=cache,
    )
    written = [] if o.out is None else write_outputs(rep, o.out)
    if o.video is not None:
        written.extend(write_timelines(rep, o.video))
    return ReproduceRun(rep, extra, written)


def check_out_dir(path: Path, option: str, *, min_free_mb: float = MIN_FREE_MB) -> None:
    """Make ``path`` and prove it writable with room to spare, before any run starts.

    Raises:
        ValueError: one line naming the option, what went wrong and the fix.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path} is a file, expected a directory: name a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".signalsight-write-test"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        if exc.errno == errno.ENOSPC:
            raise ValueError(
                f"{option} {path}: no space left on the device: free some space or name "
                "a directory on another disk"
            ) from None
        raise ValueError(
            f"{option} {path} is not writable ({why}): name a directory you can write, "
            f"e.g. {option} ~/signalsight-results"
        ) from None
    free_mb = shutil.disk_usage(path).free / 1e6
    if free_mb < min_free_mb:
        raise ValueError(
            f"{option} {path}: only {free_mb:.0f} MB free on its disk, expected at least "
            f"{min_free_mb:.0f} MB: free some space or name a directory on another disk"
        )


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
