"""Experiments 1 and 2 of the paper: every group under fixed-time and smart control.

The 8 table rows are 7 distinct simulations per controller (group 0.150 of experiment 1 and 50/50 of
experiment 2 are the same 35/37 scenario), run in a process pool (libsumo allows one simulation per
process). Results do not depend on the pool: a run is fully determined by its scenario and config.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from signalsight.experiments.interrupted import Interrupted
from signalsight.experiments.paper.groups import PaperGroup, paper_groups
from signalsight.provenance import provenance
from signalsight.sim.metrics import RunMetrics
from signalsight.sim.network import TwoRingNetwork, build_two_ring_network
from signalsight.sim.runner import RunConfig, RunResult, run_ring
from signalsight.sim.scenario import RingScenario

__all__ = [
    "Interrupted",
    "Job",
    "Progress",
    "Reproduction",
    "RunCache",
    "job_weight",
    "reproduce",
    "row_for",
    "run_jobs",
    "write_outputs",
    "write_timelines",
]


@dataclass(frozen=True)
class Job:
    scenario: RingScenario
    config: RunConfig

    @property
    def key(self) -> tuple[Any, ...]:
        """What makes two jobs the same run (equal keys run once)."""
        c = self.config
        vision = repr(c.vision) if c.sensor == "vision" else None
        return (
            self.scenario.left,
            self.scenario.right,
            c.fixed_greens_s,
            c.controller,
            c.sensor,
            c.seed,
            c.duration_s,
            vision,
        )


def _run_job(args: tuple[Job, TwoRingNetwork]) -> tuple[Job, RunResult]:
    job, network = args
    return job, run_ring(job.scenario, network, job.config)


VISION_WEIGHT = 300.0  # a 900-s vision run took 577 s (median of 14), a truth run 1.3-1.9 s


def job_weight(job: Job) -> float:
    """What a run costs beside the others (simulated seconds, vision runs weighted), for the
    longest-first order and the ETA."""
    w = float(job.config.duration_s)
    return w * VISION_WEIGHT if job.config.sensor == "vision" else w


@runtime_checkable
class Progress(Protocol):
    """What :func:`run_jobs` reports to: the number of runs at the start, each run as it ends."""

    def start(self, total: int, total_weight: float) -> None: ...

    def finished(self, job: Job, result: RunResult, done: int, *, cached: bool) -> None: ...


class RunCache:
    """Finished runs kept on disk (``DIR/runs/``), so that an interrupted reproduction resumes.

    A run is stored under a digest of everything that makes it (its scenario, its whole config,
    the signalsight version, a hash of its source, SUMO's versions, the bundled model's hash for
    a camera run), written to a temporary file and renamed, so that a kill leaves no
    half file. A file that cannot be read back is run again.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)

    @staticmethod
    def _digest(job: Job) -> str:
        from signalsight import __version__
        from signalsight.provenance import build_identity

        # the code's own hash too: a run kept by an older signalsight is run again
        build = build_identity(vision=job.config.sensor == "vision")
        text = f"{__version__}|{build}|{job.scenario!r}|{job.config!r}"
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]

    def path(self, job: Job) -> Path:
        return self.directory / f"{self._digest(job)}.pkl"

    def get(self, job: Job) -> RunResult | None:
        path = self.path(job)
        if not path.is_file():
            return None
        try:
            with path.open("rb") as fh:
                stored_job, result = pickle.load(fh)
        except Exception:  # a file from another version, or damaged: run it again
            return None
        if stored_job != job or not isinstance(result, RunResult):
            return None
        return result

    def put(self, job: Job, result: RunResult) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.path(job)
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as fh:
            pickle.dump((job, result), fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)

    def __len__(self) -> int:
        return len(list(self.directory.glob("*.pkl"))) if self.directory.is_dir() else 0


def run_jobs(
    jobs: Sequence[Job],
    network: TwoRingNetwork,
    *,
    workers: int = 0,
    progress: Progress | Callable[[int, int, Job], None] | None = None,
    cache: RunCache | None = None,
) -> dict[tuple[Any, ...], RunResult]:
    """Run ``jobs`` (serially when ``workers`` is 1, else in a pool of ``workers`` processes;
    0 means one per CPU core), the costliest first. Returns results keyed by :attr:`Job.key`.

    With a ``cache``, runs already in it are read back, and each run is stored as it finishes.
    Ctrl-C or SIGTERM (as ``KeyboardInterrupt``) stops the workers and raises
    :class:`Interrupted`; the runs finished by then stay in the cache.

    ``progress``: a :class:`Progress`, or a plain ``progress(done, total, job)`` callable.
    """
    unique = sorted({j.key: j for j in jobs}.values(), key=job_weight, reverse=True)
    report = _as_progress(progress)
    results: dict[tuple[Any, ...], RunResult] = {}
    if report is not None:
        report.start(len(unique), sum(job_weight(j) for j in unique))
    done = 0

    def finish(job: Job, result: RunResult, *, cached: bool) -> None:
        nonlocal done
        results[job.key] = result
        done += 1
        if cache is not None and not cached:
            cache.put(job, result)
        if report is not None:
            report.finished(job, result, done, cached=cached)

    pending = []
    for job in unique:
        stored = cache.get(job) if cache is not None else None
        if stored is not None:
            finish(job, stored, cached=True)
        else:
            pending.append(job)
    n_workers = workers or min(len(pending), os.cpu_count() or 1)
    try:
        if n_workers <= 1:
            for job in pending:
                finish(job, run_ring(job.scenario, network, job.config), cached=False)
            return results
        _run_pool(pending, network, n_workers, finish)
    except KeyboardInterrupt:
        raise Interrupted(done, len(unique), None if cache is None else cache.directory) from None
    return results


def _run_pool(
    pending: Sequence[Job],
    network: TwoRingNetwork,
    n_workers: int,
    finish: Callable[..., None],
) -> None:
    """The runs in a process pool; on an interrupt the workers are stopped at once (their runs
    are lost, the finished ones are not)."""
    pool = ProcessPoolExecutor(max_workers=n_workers, initializer=_worker_init)
    try:
        futures = [pool.submit(_run_job, (job, network)) for job in pending]
        for fut in as_completed(futures):
            job, result = fut.result()
            finish(job, result, cached=False)
    except BaseException:
        procs = list(getattr(pool, "_processes", {}).values())
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _worker_init() -> None:
    """Workers leave Ctrl-C to the parent, which stops them (no traceback from each), and die
    on the parent's SIGTERM: a forked worker must not keep the command line's handler, which
    would turn it into an exception that the pool reports and then takes the next run."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class _CallbackProgress:
    """A plain ``progress(done, total, job)`` callable as a :class:`Progress`."""

    def __init__(self, callback: Callable[[int, int, Job], None]) -> None:
        self.callback = callback
        self.total = 0

    def start(self, total: int, total_weight: float) -> None:
        self.total = total

    def finished(self, job: Job, result: RunResult, done: int, *, cached: bool) -> None:
        self.callback(done, self.total, job)


def _as_progress(progress: Progress | Callable[[int, int, Job], None] | None) -> Progress | None:
    if progress is None or isinstance(progress, Progress):
        return progress
    return _CallbackProgress(progress)


def row_for(group: PaperGroup | None, result: RunResult) -> dict[str, Any]:
    """One machine-readable row (names are stable: other tools read them)."""
    m = result.metrics
    if not isinstance(m, RunMetrics):
        raise TypeError(f"row_for takes a ring run, got {type(m).__name__} metrics")
    controller = result.config.controller
    in_paper = group is not None and controller in group.paper
    row: dict[str, Any] = {
        "experiment": group.experiment if group else None,
        "group": group.group if group else result.label,
        "left": result.left,
        "right": result.right,
        "controller": controller,
        "sensor": None if controller in ("fixed", "webster-fixed") else result.config.sensor,
        "avg_speed_kmh": m.avg_speed_kmh,
        "time_lost_per_pass_s": m.time_lost_per_pass_s,
        "sumo_time_loss_per_pass_s": m.sumo_time_loss_per_pass_s,
        "paper_avg_speed_kmh": group.paper_value(controller, "avg_speed_kmh")
        if group is not None and in_paper
        else None,
        "paper_time_lost_per_pass_s": group.paper_value(controller, "time_lost_s")
        if group is not None and in_paper
        else None,
        "stops_per_pass": m.stops_per_pass,
        "waiting_time_per_pass_s": m.waiting_time_per_pass_s,
        "passes": m.passes,
        "vehicles": m.vehicles,
        "initial_greens_s": list(result.greens_s),
        "mean_cycle_s": result.mean_cycle_s,
        "n_cycles": len(result.cycles),
        "guard_violations": result.guard_violations,
        "service_overrides": result.service_overrides,
        "duration_s": result.config.duration_s,
        "seed": result.config.seed,
        "qmax_veh_h": result.config.qmax_veh_h,
        "formula": result.config.formula if controller == "smart" else None,
        "drivers": result.config.drivers,
        "controller_params": result.controller_params,
        "counting_accuracy": result.counting_accuracy,
        "vision": result.vision,
        "wall_s": result.wall_s,
    }
    return row


@dataclass
class Reproduction:
    rows: list[dict[str, Any]]
    results: dict[tuple[Any, ...], RunResult]
    seed: int
    duration_s: float
    qmax_veh_h: float
    qmax_source: str
    formula: str
    wall_s: float

    def to_dict(self, argv: Sequence[str] | None = None) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "duration_s": self.duration_s,
            "qmax_veh_h": self.qmax_veh_h,
            "qmax_source": self.qmax_source,
            "formula": self.formula,
            "wall_s": self.wall_s,
            "provenance": provenance(argv),
            "rows": self.rows,
        }


def reproduce(
    *,
    base: RunConfig,
    experiments: Sequence[int] = (1, 2),
    workers: int = 0,
    network: TwoRingNetwork | None = None,
    progress: Progress | Callable[[int, int, Job], None] | None = None,
    sensors: Sequence[str] = ("truth",),
    controllers: Sequence[str] = (),
    ours: str | None = None,
    cache: RunCache | None = None,
) -> Reproduction:
    """Run the paper's groups under fixed-time control and under smart control with each of
    ``sensors`` (``truth``, ``vision``); rows in the paper's table order (fixed, then smart by
    sensor, then ``ours`` by sensor — our controller beside the paper's, rows marked
    ``"role": "ours"``), then one row per group for each of ``controllers`` (other registry
    names) with the truth sensor."""
    started = time.perf_counter()
    net = network or build_two_ring_network()
    groups = [g for g in paper_groups() if g.experiment in experiments]
    plan: list[tuple[PaperGroup, Job]] = []
    for g in groups:
        scenario = RingScenario(g.left, g.right, label=g.group)
        fixed = replace(base, controller="fixed", sensor="truth", fixed_greens_s=g.fixed_greens_s)
        plan.append((g, Job(scenario, fixed)))
        for sensor in sensors:
            smart = replace(fixed, controller="smart", sensor=sensor)
            plan.append((g, Job(scenario, smart)))
        if ours:
            for sensor in sensors:
                plan.append((g, Job(scenario, replace(fixed, controller=ours, sensor=sensor))))
    n_paper = len(plan)
    for g in groups:
        scenario = RingScenario(g.left, g.right, label=g.group)
        for name in controllers:
            if name in ("fixed", "smart"):
                continue
            cfg = replace(base, controller=name, sensor="truth", fixed_greens_s=g.fixed_greens_s)
            plan.append((g, Job(scenario, cfg)))
    # run_jobs takes the long runs first, so that the pool's last minutes are not one vision run
    results = run_jobs(
        [job for _, job in plan], net, workers=workers, progress=progress, cache=cache
    )
    rows = [row_for(g, results[job.key]) for g, job in plan]
    for (_, job), row in zip(plan[:n_paper], rows, strict=False):
        if ours and job.config.controller == ours:
            row["role"] = "ours"
    return Reproduction(
        rows=rows,
        results=results,
        seed=base.seed,
        duration_s=base.duration_s,
        qmax_veh_h=base.qmax_veh_h,
        qmax_source=base.qmax_source,
        formula=base.formula,
        wall_s=time.perf_counter() - started,
    )


def write_timelines(rep: Reproduction, out: Path) -> list[Path]:
    """One signal timeline figure per smart run (phases, greens per cycle, measured flows)."""
    from signalsight.experiments.paper.timeline import timeline_figure

    written = []
    for result in rep.results.values():
        if result.config.controller != "smart":
            continue
        run = {
            "duration_s": result.config.duration_s,
            "transitions": result.transitions,
            "cycles": result.cycles,
            "plans": result.plans,
        }
        name = f"timeline_{result.left}-{result.right}_{result.config.sensor}.png"
        title = (
            f"group {result.label}: {result.left} / {result.right} vehicles, smart control, "
            f"{result.config.sensor} sensor"
        )
        written.append(timeline_figure(run, Path(out) / name, title=title))
    return written


def write_outputs(rep: Reproduction, out: Path, argv: Sequence[str] | None = None) -> list[Path]:
    """results.json, results.md (the results page), results.csv and the performance figures
    into ``out``."""
    import json

    import pandas as pd

    from signalsight.experiments.paper.report import performance_figures

    out.mkdir(parents=True, exist_ok=True)
    written = []
    from signalsight.experiments.paper.results_page import results_markdown

    data = rep.to_dict(argv)
    path = out / "results.json"
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    written.append(path)
    path = out / "results.md"  # the page docs/results.md is made of
    path.write_text(results_markdown(data), encoding="utf-8")
    written.append(path)
    path = out / "results.csv"
    pd.DataFrame(rep.rows).drop(columns=["initial_greens_s", "vision"]).to_csv(path, index=False)
    written.append(path)
    written.extend(performance_figures(rep.rows, out))
    return written
