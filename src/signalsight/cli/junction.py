"""``signalsight junction show|four-arm``: parse, call
:func:`~signalsight.experiments.commands.junctions.junction_info` or
:func:`~signalsight.sim.fourarm.build_four_arm`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import print_json

__all__ = ["four_arm", "show"]

Net = Annotated[Path | None, typer.Option("--net", help="The .net.xml of the junction.")]
Sumocfg = Annotated[Path | None, typer.Option("--sumocfg", help="Or its SUMO configuration.")]
Tls = Annotated[str | None, typer.Option("--tls", help="Traffic light id.")]


def show(
    net: Net = None, sumocfg: Sumocfg = None, tls: Tls = None, as_json: opt.Json = False
) -> None:
    """Print the stages (green links, program green, amber, all-red, lanes) signalsight reads
    from a traffic light's program, its conflicts, and the hi-res log's map of it: each stage's
    NEMA phases and each lane's detector channels.

    Example: signalsight junction show --sumocfg my/junction.sumocfg
    """
    from signalsight.experiments.commands.junctions import junction_info

    info = junction_info(net, sumocfg, tls)
    if as_json:
        print_json(info)
        return
    console = Console()
    console.print(_stages_table(info))
    console.print(_detectors_table(info["nema"]))


def four_arm(
    out: Annotated[Path, typer.Option("--out", help="Folder for the net, routes, sumocfg.")],
    end: Annotated[float, typer.Option("--end", help="Demand period, s.")] = 3600.0,
) -> None:
    """Write the four-arm test junction (two lanes per approach, protected left phase,
    Poisson demand) with netconvert: four_arm.net.xml, .rou.xml and .sumocfg.

    Example: signalsight junction four-arm --out four_arm && signalsight simulate --sumocfg
    four_arm/four_arm.sumocfg --controller actuated
    """
    from signalsight.sim.fourarm import build_four_arm

    built = build_four_arm(out, end_s=end)
    for path in (built.net_file, built.route_file, built.sumocfg):
        typer.echo(str(path))


_COLUMNS = ("stage", "links (G protected, g permitted)", "program green s", "amber s",
            "all-red s", "critical lanes", "NEMA phases")  # fmt: skip


def _stages_table(info: dict[str, Any]) -> Table:
    t = Table(
        title=f"traffic light {info['tls_id']}: {len(info['stages'])} stages, "
        f"{info['links']} links, lost time {info['lost_time_s']:g} s",
        title_justify="left",
    )
    for col in _COLUMNS:
        t.add_column(col)
    for k, s in enumerate(info["stages"]):
        t.add_row(
            str(k),
            s["green"],
            f"{s['green_s']:g}",
            f"{s['amber_s']:g}",
            f"{s['all_red_s']:g}",
            ", ".join(s["critical_lanes"]),
            " + ".join(map(str, info["nema"]["stage_phases"][k])),
        )
    return t


def _detectors_table(nema: dict[str, Any]) -> Table:
    rings = nema["rings"]
    barriers = " | ".join(" ".join(map(str, b)) for b in nema["barriers"])
    t = Table(
        title=f"hi-res log detector channels (phases in ring 1: "
        f"{', '.join(p for p, r in rings.items() if r == 1)}; ring 2: "
        f"{', '.join(p for p, r in rings.items() if r == 2) or '-'}; barriers {barriers})",
        title_justify="left",
    )
    for col in ("channel", "lane", "phase", "function", "zone, m from the stop line"):
        t.add_column(col)
    for d in nema["detectors"]:
        t.add_row(
            str(d["channel"]), d["lane"], str(d["phase"]), d["function"],
            f"{d['near_m']:g}-{d['far_m']:g}",
        )  # fmt: skip
    return t
