"""The paper's experiment groups and published numbers, from ``paper_tables.json``.

``paper_tables.json`` is a transcription of Tables I–VIII of the paper (``shared/paper``), shipped
with the package so the reproduction needs nothing outside it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

__all__ = ["PaperGroup", "constants", "find_group", "paper_groups"]


@dataclass(frozen=True)
class PaperGroup:
    """One row of Tables I/II with the paper's results for it (Tables III–VIII)."""

    experiment: int
    group: str
    left: int
    right: int
    fixed_greens_s: tuple[float, float]
    fixed_cycle_s: float
    paper: dict[str, dict[str, float]]  # {"fixed": {...}, "smart": {...}}
    flow_veh_s: float | None = None

    def paper_value(self, controller: str, key: str) -> float:
        return float(self.paper[controller][key])


@cache
def _tables() -> dict[str, Any]:
    tables = resources.files("signalsight.experiments.paper").joinpath("paper_tables.json")
    text = tables.read_text()
    data: dict[str, Any] = json.loads(text)
    return data


def constants() -> dict[str, Any]:
    """The paper's constants (amber, all-red, q_max 1679 veh/h, ring lengths, …)."""
    return dict(_tables()["constants"])


def paper_groups(experiment: int | None = None) -> list[PaperGroup]:
    """The groups of experiment 1 (flows 0.100–0.175 veh/s) and 2 (splits 50/50–80/20)."""
    out = []
    for number, key in ((1, "experiment_1"), (2, "experiment_2")):
        if experiment is not None and experiment != number:
            continue
        for row in _tables()[key]:
            out.append(
                PaperGroup(
                    experiment=number,
                    group=row["group"],
                    left=row["left"],
                    right=row["right"],
                    fixed_greens_s=(row["fixed_green_s"][0], row["fixed_green_s"][1]),
                    fixed_cycle_s=row["fixed_cycle_s"],
                    paper={"fixed": row["fixed"], "smart": row["smart"]},
                    flow_veh_s=row.get("flow_veh_s"),
                )
            )
    return out


def find_group(name: str) -> PaperGroup:
    """A group by its paper label ("0.150", "80/20"); ValueError listing the labels otherwise."""
    for g in paper_groups():
        if g.group == name.strip():
            return g
    labels = ", ".join(sorted({g.group for g in paper_groups()}))
    raise ValueError(f"unknown group {name!r}: expected one of {labels}")
