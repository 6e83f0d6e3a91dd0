"""``--qmax``: the maximum flow that feeds the Webster flow ratios — the paper's 1679 veh/h, our
calibrated value, or a given number (:func:`resolve_qmax`)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.calibration_cache import cache_file_path, load_or_calibrate

__all__ = ["QmaxChoice", "paper_qmax_veh_h", "resolve_qmax"]


def paper_qmax_veh_h() -> float:
    """The paper's maximum flow on its own VTD map (Sec. III-B), from ``paper_tables.json``.

    >>> paper_qmax_veh_h()
    1679.0
    """
    text = (
        resources.files("signalsight.experiments.paper")
        .joinpath("paper_tables.json")
        .read_text(encoding="utf-8")
    )
    return float(json.loads(text)["constants"]["max_flow_veh_h"])


@dataclass(frozen=True)
class QmaxChoice:
    """The maximum flow that feeds the Webster flow ratios, and where it came from."""

    qmax_veh_h: float
    source: str

    def to_dict(self) -> dict[str, float | str]:
        return {"qmax_veh_h": self.qmax_veh_h, "source": self.source}


def resolve_qmax(
    spec: str,
    *,
    seed: int = 0,
    cache_file: Path | None = None,
    progress: Any = None,
) -> QmaxChoice:
    """Turn a ``--qmax`` value into a maximum flow.

    Args:
        spec: ``paper`` (the paper's 1679 veh/h), ``calibrated`` (ours, see
            :func:`calibrated_qmax`) or a positive number in veh/h.
        seed, cache_file, progress: passed to :func:`calibrated_qmax` for ``calibrated``.

    Raises:
        ValueError: anything else.

    >>> resolve_qmax("paper")
    QmaxChoice(qmax_veh_h=1679.0, source='paper (Sec. III-B, VTD map)')
    >>> resolve_qmax("1800")
    QmaxChoice(qmax_veh_h=1800.0, source='given (--qmax 1800)')
    """
    text = str(spec).strip()
    word = text.lower()
    if word == "paper":
        return QmaxChoice(paper_qmax_veh_h(), "paper (Sec. III-B, VTD map)")
    if word == "calibrated":
        path = cache_file or cache_file_path()
        record, _ = load_or_calibrate(seed=seed, cache_file=path, progress=progress)
        return QmaxChoice(
            record.fit.q_max_veh_h,
            f"calibrated (SUMO ring sweep, seed {record.seed}, key {record.key}, {path})",
        )
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"--qmax expects paper, calibrated or a positive number in veh/h, got {spec!r}"
        )
    return QmaxChoice(value, f"given (--qmax {text})")
