"""``signalsight compare`` as a library call: its options checked (before anything is written to
``--out``) and turned into a :func:`~signalsight.experiments.compare.core.compare` run, the
outputs written."""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from signalsight.experiments.compare.core import Comparison, Progress

__all__ = ["DEFAULT_CONTROLLERS", "CompareOptions", "compare_from_options"]

DEFAULT_CONTROLLERS = (
    "fixed", "best-fixed", "actuated", "delay-based", "max-pressure", "smart", "sotl", "lookahead",
)  # fmt: skip


@dataclass(frozen=True)
class CompareOptions:
    """The ``compare`` options (the command line's, parsed; the scenarios are
    :func:`~signalsight.experiments.compare.scenarios.parse_scenarios` names)."""

    scenarios: str = "paper"
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    seeds: int = 10
    tune_seeds: int = 2
    sensor: str = "truth"
    reference: str = "fixed"
    metric: str | None = None
    duration: float = 900.0
    workers: int = 0
    address: str | None = None
    out: Path | None = None
    vision_option: tuple[tuple[str, Any], ...] = ()
    controller_option: tuple[tuple[str, str, Any], ...] = ()  # (controller, key, value)
    hires_log: Path | None = None
    atspm: bool | None = None  # None: when the atspm package is installed
    rules: str = "paper"


def compare_from_options(
    o: CompareOptions, progress: Progress | None = None
) -> tuple[Comparison, list[Path]]:
    """Check the options, compare, write ``comparison.json/.csv/.png`` into ``--out``.

    Returns the comparison and the files written.

    Raises:
        ValueError: a bad option (the message names it).
    """
    from signalsight.experiments.compare.core import check_request, compare
    from signalsight.experiments.compare.report import write_outputs
    from signalsight.experiments.compare.scenarios import parse_scenarios
    from signalsight.experiments.compare.tasks import Store
    from signalsight.sim.controllers import get_controller
    from signalsight.vision.sensor import VisionConfig

    names = list(o.controllers)
    if o.sensor == "vision" and o.controllers == DEFAULT_CONTROLLERS:
        # the default list under the cameras: without the logics that read SUMO's own detectors
        names = [
            n for n in names if get_controller(n if n != "best-fixed" else "fixed").camera_input
        ]
    vision = tuple(o.vision_option)
    known = {f.name for f in fields(VisionConfig)}
    for key, _ in vision:
        if key not in known:
            raise ValueError(
                f"--vision-option {key!r} is not a camera setting: expected one of "
                f"{', '.join(sorted(known))}"
            )
    replace(VisionConfig(), **dict(vision))  # a bad value fails here, in one line
    fixed_options: dict[str, tuple[tuple[str, Any], ...]] = {}
    for name, key, value in o.controller_option:
        if name not in names:
            given = f"{name}:{key}={value if isinstance(value, str) else json.dumps(value)}"
            raise ValueError(
                f"--controller-option expects NAME:KEY=VALUE with NAME one of --controllers, "
                f"got {given!r}"
            )
        get_controller(name).check_options({key: value})
        fixed_options[name] = (*fixed_options.get(name, ()), (key, value))
    specs = parse_scenarios(o.scenarios)
    check_request(  # before anything is written to --out
        names, o.reference, seeds=o.seeds, tune_seeds=o.tune_seeds, sensor=o.sensor,
        workers=o.workers, rules=o.rules, specs=specs,
    )  # fmt: skip
    atspm = _atspm_wanted(o.atspm)
    if o.hires_log is not None:
        if o.hires_log.exists() and not o.hires_log.is_dir():
            raise ValueError(
                f"--hires-log expects a folder for one log per run, got file {o.hires_log}"
            )
        o.hires_log.mkdir(parents=True, exist_ok=True)
    result = compare(
        specs,
        names,
        seeds=o.seeds,
        tune_seeds=o.tune_seeds,
        sensor=o.sensor,
        reference=o.reference,
        metric=o.metric,
        duration_s=o.duration,
        workers=o.workers,
        address=o.address,
        store=Store(o.out) if o.out is not None else None,
        progress=progress,
        vision=vision,
        fixed_options=fixed_options,
        atspm=atspm,
        hires_dir=None if o.hires_log is None else str(o.hires_log.resolve()),
        rules=o.rules,
    )
    return result, [] if o.out is None else write_outputs(result, o.out)


def _atspm_wanted(asked: bool | None) -> bool:
    """``--atspm`` needs the package; by default it is on where the package is installed."""
    import importlib.util

    have = importlib.util.find_spec("atspm") is not None
    if asked and not have:
        raise ValueError("--atspm needs the atspm package: pip install 'signalsight[atspm]'")
    return have if asked is None else asked
