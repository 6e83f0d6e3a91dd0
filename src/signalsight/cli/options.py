"""The options several commands share, defined once as typer ``Annotated`` aliases.

The help texts that list choices are built from the registries, not by hand: detector backends
from :mod:`signalsight.vision.detect.base`, conditions from
:data:`signalsight.vision.render.CONDITION_NAMES`, controllers from
:data:`signalsight.sim.controllers.CONTROLLERS`, sensors from
:data:`signalsight.sim.run_types.SENSORS`, drivers from :data:`signalsight.sim.scenario.DRIVERS`.
"""

# no `from __future__ import annotations`: typer reads these annotations at definition time

from pathlib import Path
from typing import Annotated

import typer

from signalsight.sim.controllers import CONTROLLERS, controller_help, controller_names
from signalsight.sim.run_types import SENSORS
from signalsight.sim.scenario import DRIVERS
from signalsight.vision.io import COUNTER_CHOICES
from signalsight.vision.render import CONDITION_NAMES
from signalsight.vision.track import TRACKER_NAMES

__all__ = [
    "BACKENDS",
    "CONDITION_NAMES",
    "COUNTER_CHOICES",
    "TRACKER_NAMES",
    "Backend",
    "Condition",
    "Controller",
    "ControllerOption",
    "DetectorOption",
    "Drivers",
    "Duration",
    "Formula",
    "Jobs",
    "Json",
    "Latency",
    "MissRate",
    "Qmax",
    "QmaxOrDefault",
    "Seed",
    "Seeds",
    "Sensor",
    "SensorOrBoth",
    "Tracker",
    "Video",
    "detector_backends",
    "one_of",
]

# what each registry entry is, for the help texts (the names themselves come from the registry)
_BACKEND_NOTES = {
    "bundled": "our small CNN, offline",
    "bgsub": "background subtraction, no weights; videos only",
    "darknet": "your Darknet weights: give --detector-option",
    "onnx": "your ONNX model: give --detector-option",
}
_SENSOR_NOTES = {
    "truth": "SUMO's own counts",
    "vision": "the cameras: detector, tracker, counter",
}
_DRIVER_NOTES = {"paper": "identical, deterministic", "sumo": "SUMO's default sigma and speedDev"}


def detector_backends() -> tuple[str, ...]:
    """The backends :func:`~signalsight.vision.detect.base.create_detector` knows, in the order
    of the notes above (the default, ``bundled``, first), any others after them."""
    from signalsight.vision.detect import backend_names

    order = list(_BACKEND_NOTES)
    return tuple(sorted(backend_names(), key=lambda n: order.index(n) if n in order else 99))


def _described(names: tuple[str, ...], notes: dict[str, str]) -> str:
    return ", ".join(f"'{n}' ({notes[n]})" if n in notes else f"'{n}'" for n in names)


def one_of(names: tuple[str, ...] | list[str]) -> str:
    """``a, b or c``."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


BACKENDS = detector_backends()
BACKEND_HELP = "Detector backend: " + _described(BACKENDS, _BACKEND_NOTES) + "."
CONDITION_HELP = f"Camera light/weather: {one_of(CONDITION_NAMES)}."
CONDITIONS_HELP = f"Camera light/weather, comma-separated, of: {', '.join(CONDITION_NAMES)}."
SENSOR_HELP = "What the controller reads: " + _described(SENSORS, _SENSOR_NOTES) + "."
CONTROLLER_HELP = "Controller: " + controller_help() + "."
CONTROLLER_NAMES = ", ".join(controller_names())
APPROACH_CONTROLLERS = tuple(s.name for s in CONTROLLERS.values() if s.needs_queues)
CONTROLLER_KEYS = "; ".join(
    f"{s.name}: {', '.join(s.options)}" for s in CONTROLLERS.values() if s.options
)
QMAX_HELP = (
    "Saturation flow per lane for the flow ratios: 'paper' (1679 veh/h, the paper's map), "
    "'calibrated' (our Greenshields fit of this SUMO replica) or a number in veh/h"
)

Json = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON only.")]
Quiet = Annotated[
    bool,
    typer.Option(
        "--quiet",
        "-q",
        help="No progress. Without it: a bar with the runs done, the runs left and an ETA on a "
        "terminal; one line per finished run on stderr otherwise (a pipe, a log file, CI).",
    ),
]
Seed = Annotated[
    int, typer.Option("--seed", help="Seed of SUMO and of every random choice of the run.")
]
Seeds = Annotated[
    str, typer.Option("--seeds", help="Evaluation seeds (never the detector's), e.g. '0-2', '0,5'.")
]
Duration = Annotated[float, typer.Option("--duration", help="Simulated seconds per run.")]
Jobs = Annotated[int, typer.Option("--jobs", help="Worker processes (0: one per core).")]
Qmax = Annotated[str, typer.Option("--qmax", help=QMAX_HELP + ".")]
QmaxOrDefault = Annotated[
    str | None,
    typer.Option("--qmax", help=QMAX_HELP + " (default: 'paper' on the rings, 1800 on a net)."),
]
Formula = Annotated[
    str,
    typer.Option(
        "--formula",
        help="Smart controller's cycle formula: 'paper' (C0 = 1.5L/|1-Y|, eq. 7) or 'webster' "
        "(C0 = (1.5L+5)/(1-Y)).",
    ),
]
DRIVERS_HELP = "Ring drivers: " + _described(tuple(DRIVERS), _DRIVER_NOTES) + "."
Drivers = Annotated[str, typer.Option("--drivers", help=DRIVERS_HELP)]
Sensor = Annotated[str, typer.Option("--sensor", help=SENSOR_HELP)]
Rules = Annotated[
    str,
    typer.Option(
        "--rules",
        help="Whose conventions the runs follow: 'paper' (ours: 0.2 s steps, a decision every "
        "step, the program's ambers of >= 3 s) or 'resco' (the RESCO benchmark's, as its code "
        "sets them: 1 s steps, a decision every 10 s, 3 s yellow, no all-red, no teleporting, "
        "200 m of view, fixed = the scenario's own program; SUMO junctions, truth sensor).",
    ),
]
METRIC_HELP = (
    "'resco-delay' (RESCO's average trip delay: timeLoss + departDelay over every vehicle of "
    "the run, a vehicle never inserted counting from its scheduled departure to the end), or a "
    "row key such as mean_time_loss_s, p95_time_loss_s, mean_stops"
)
SensorOrBoth = Annotated[
    str,
    typer.Option(
        "--sensor",
        help=SENSOR_HELP.removesuffix(".")
        + ", or 'both' (a run with each per group; the vision runs take minutes, the truth "
        "runs seconds).",
    ),
]
Backend = Annotated[str, typer.Option("--backend", help=BACKEND_HELP)]
DetectorOption = Annotated[
    list[str] | None,
    typer.Option(
        "--detector-option",
        help="KEY=VALUE for the detector backend's config (repeatable), e.g. "
        "weights=yolov4-tiny.weights cfg=yolov4-tiny.cfg (darknet), model=yolov8n.onnx (onnx), "
        "letterbox=false, nms_iou=0.5.",
    ),
]
Condition = Annotated[str, typer.Option("--condition", help=CONDITION_HELP)]
Controller = Annotated[str, typer.Option("--controller", help=CONTROLLER_HELP)]
ControllerOption = Annotated[
    list[str] | None,
    typer.Option(
        "--controller-option",
        help=f"KEY=VALUE for the controller (repeatable), e.g. hold_s=8; keys: {CONTROLLER_KEYS}.",
    ),
]
MissRate = Annotated[
    float,
    typer.Option(
        "--miss-rate", help="Vision: lose each detection with this probability (seeded; ablations)."
    ),
]
Latency = Annotated[
    float,
    typer.Option("--latency", help="Vision: extra seconds between a frame and its processing."),
]
Tracker = Annotated[str, typer.Option("--tracker", help=f"Tracker: {one_of(TRACKER_NAMES)}.")]
Video = Annotated[
    Path | None,
    typer.Option(
        "--video",
        help="Write the annotated camera videos of the vision runs and a signal timeline figure "
        "per smart run into this folder.",
    ),
]
