"""CLI commands about junctions: ``signalsight junction show`` (what signalsight reads from a
SUMO traffic light) and ``signalsight junction four-arm`` (write the four-arm test junction)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = ["describe_junction", "register"]


def describe_junction(net_file: Path, tls_id: str | None = None) -> dict[str, Any]:
    """The stages, clearances, lanes and conflicts signalsight reads from a traffic light."""
    from signalsight.sim.junction import read_junction

    j = read_junction(net_file, tls_id)
    return {
        "tls_id": j.name,
        "links": j.n_links,
        "lost_time_s": j.lost_time_s,
        "stages": [
            {
                "green": s.green,
                "green_s": s.green_s,
                "amber_s": s.amber_s,
                "all_red_s": s.all_red_s,
                "lanes": list(j.stage_lanes(k)),
                "critical_lanes": list(j.critical_lanes(k)),
            }
            for k, s in enumerate(j.stages)
        ],
        "link_lanes": [
            {"link": i, "from": a, "to": b}
            for i, (a, b) in enumerate(zip(j.link_lanes, j.link_out_lanes, strict=True))
        ],
        "conflicts": {str(i): sorted(f) for i, f in enumerate(j.conflicts.foes) if f},
        "yields": {str(i): sorted(y) for i, y in enumerate(j.conflicts.yields) if y},
    }


def register(*, app: typer.Typer) -> None:
    junction_app = typer.Typer(
        help="Inspect a SUMO traffic light as signalsight reads it, or write the test junction.",
        no_args_is_help=True,
    )
    app.add_typer(junction_app, name="junction")

    @junction_app.command("show")
    def show(
        net: Annotated[
            Path | None, typer.Option("--net", help="The .net.xml of the junction.")
        ] = None,
        sumocfg: Annotated[
            Path | None, typer.Option("--sumocfg", help="Or its SUMO configuration.")
        ] = None,
        tls: Annotated[str | None, typer.Option("--tls", help="Traffic light id.")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
    ) -> None:
        """Print the stages (green links, program green, amber, all-red, lanes) signalsight reads
        from a traffic light's program, and its conflicts.

        Example: signalsight junction show --sumocfg my/junction.sumocfg
        """
        from signalsight.sim.netscenario import load_sumocfg

        if (net is None) == (sumocfg is None):
            raise ValueError("give one of --net FILE or --sumocfg FILE")
        net_file = net if net is not None else load_sumocfg(sumocfg).net_file  # type: ignore[arg-type]
        info = describe_junction(net_file, tls)
        if as_json:
            sys.stdout.write(json.dumps(info, indent=2) + "\n")
            return
        from rich.console import Console
        from rich.table import Table

        t = Table(
            title=f"traffic light {info['tls_id']}: {len(info['stages'])} stages, "
            f"{info['links']} links, lost time {info['lost_time_s']:g} s",
            title_justify="left",
        )
        for col in (
            "stage",
            "links (G protected, g permitted)",
            "program green s",
            "amber s",
            "all-red s",
            "critical lanes",
        ):
            t.add_column(col)
        for k, s in enumerate(info["stages"]):
            t.add_row(
                str(k),
                s["green"],
                f"{s['green_s']:g}",
                f"{s['amber_s']:g}",
                f"{s['all_red_s']:g}",
                ", ".join(s["critical_lanes"]),
            )
        Console().print(t)

    @junction_app.command("four-arm")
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
