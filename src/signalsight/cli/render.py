"""``signalsight render``: parse, call
:func:`~signalsight.experiments.commands.render.render_rings`,
print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, TextColumn, TimeElapsedColumn

from signalsight.cli import options as opt
from signalsight.cli.common import Bars, err
from signalsight.experiments.commands.render import CAMERA_CHOICES
from signalsight.sim.scenario import VEHICLE_MIXES

__all__ = ["render_command"]

_MIX_NOTES = {
    "cars": "the paper's: every vehicle a Giulia",
    "urban": "82 % cars, 8 % vans, 4 % trucks, 3 % buses, 3 % motorbikes",
}

Left = Annotated[int, typer.Option("--left", help="Vehicles on the left ring.")]
Right = Annotated[int, typer.Option("--right", help="Vehicles on the right ring.")]
Camera = Annotated[str, typer.Option("--camera", help=f"{opt.one_of(CAMERA_CHOICES)}.")]
VehicleMix = Annotated[
    str,
    typer.Option(
        "--vehicle-mix",
        help="Vehicle kinds: "
        + ", ".join(f"{m} ({_MIX_NOTES[m]})" if m in _MIX_NOTES else m for m in VEHICLE_MIXES)
        + ".",
    ),
]


def render_command(
    left: Left,
    right: Right,
    camera: Camera = "all",
    duration: opt.Duration = 60.0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("render"),
    condition: opt.Condition = "day",
    seed: opt.Seed = 0,
    fps: Annotated[float, typer.Option("--fps", help="Camera frames per second.")] = 5.0,
    width: Annotated[int, typer.Option("--width", help="Frame width in pixels.")] = 640,
    height: Annotated[int, typer.Option("--height", help="Frame height in pixels.")] = 360,
    vehicle_mix: VehicleMix = "cars",
) -> None:
    """Simulate the two rings (fixed-time control) and film the junction cameras, with ground truth.

    With --camera all: a 4-click calibration per camera and serve.toml (then: serve --config).

    Example: signalsight render --left 44 --right 30 --camera all --duration 120 --out cams
    """
    from signalsight.experiments.commands.render import render_rings

    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
        TimeElapsedColumn(),
    )
    with Bars(*columns) as bars:
        _, lines = render_rings(
            left,
            right,
            camera=camera,
            duration=duration,
            out=out,
            condition=condition,
            seed=seed,
            fps=fps,
            width=width,
            height=height,
            vehicle_mix=vehicle_mix,
            progress=lambda what, t_s, total: bars.update(
                description=what, completed=t_s, total=total
            ),
        )
    for line in lines:
        err.print(line)
