"""Every operating point of the bundled detector: input size x threshold (a script, not a test).

Issue 23 asks of the default detector precision >= 0.90 and recall >= 0.85 on the real benchmark
(vehicles >= 32 px tall) and, on our renders, >= 0.95 by day. A threshold or an input size is the
cheapest thing a user can change; this script asks whether any of them meets the targets, so that
what is left to change is the model.

Per input size, the detector runs once on every image at a floor threshold (``--floor``, 0.05);
greedy matching takes detections by descending score, so every higher threshold is a prefix of
that one list (:func:`~signalsight.vision.detect.evaluate.precision_recall_curve`).
Reported per size and data set:

- AP50, and precision / recall at the model card's threshold (what the default runs);
- precision / recall at the threshold with the best F1 on the validation scenes (``--val``,
  never reported elsewhere; chosen as the training's ``choose_threshold`` chooses it, at this
  size): a threshold chosen without looking at the benchmark;
- the highest recall with precision >= 0.90, the highest precision with recall >= 0.85 (``-``:
  never reached), and the recall at the floor (what the model finds at all);
- the median milliseconds of one ``detect`` call over the benchmark's images in this run (one
  thread; the ``bench detect`` table in docs/detection.md is the careful figure).

Renders (``--render-seeds``, evaluation seeds only; day; 640x360 frames, the four cameras): the
same, targets >= 50 % visible and >= 8 px tall (the ``evaluate detect`` rule).

    python benchmarks/detector_operating_points.py [--sizes 448x256,512x288,640x352,896x512]
        [--dataset data/real-cameras] [--val data/real-val] [--render-seeds 0-1]
        [--render-frames 30] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.cli.parsing import parse_seeds, parse_size
from signalsight.provenance import provenance
from signalsight.vision.detect import (
    MetricsAccumulator,
    average_precision,
    best_f1_threshold,
    create_detector,
    load_dataset,
    match_frame,
    precision_recall_curve,
)

TARGET_PRECISION = 0.90
TARGET_RECALL = 0.85


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """``"448x256,640x352"`` -> ``[(448, 256), (640, 352)]`` (width x height, multiples of 32)."""
    sizes = [parse_size(part, "--sizes") for part in text.split(",")]
    for w, h in sizes:
        if w % 32 or h % 32:
            raise ValueError(f"--sizes: width and height must be multiples of 32, got {w}x{h}")
    return sizes


def operating_points(
    acc: MetricsAccumulator, card_threshold: float, val_threshold: float | None
) -> dict[str, Any]:
    """The figures of one (size, data set) from detections pooled at the floor threshold."""
    conf, tp = acc.pooled()
    score, precision, recall, last = precision_recall_curve(conf, tp, acc.n_targets)

    def at(threshold: float) -> dict[str, float | None]:
        k = int(np.searchsorted(-score, -threshold, side="right"))  # detections >= threshold
        if k == 0:
            return {"threshold": round(threshold, 3), "precision": None, "recall": 0.0}
        return {
            "threshold": round(threshold, 3),
            "precision": round(float(precision[k - 1]), 4),
            "recall": round(float(recall[k - 1]), 4),
        }

    ok_p = last & (precision >= TARGET_PRECISION)
    ok_r = last & (recall >= TARGET_RECALL)
    return {
        "targets": acc.n_targets,
        "ap50": round(average_precision(conf, tp, acc.n_targets), 4),
        "at_card_threshold": at(card_threshold),
        "at_val_f1_threshold": None if val_threshold is None else at(val_threshold),
        "best_recall_at_precision_0.90": round(float(recall[ok_p].max()), 4)
        if ok_p.any()
        else None,
        "best_precision_at_recall_0.85": round(float(precision[ok_r].max()), 4)
        if ok_r.any()
        else None,
        "recall_at_floor": round(float(recall[-1]), 4) if len(recall) else 0.0,
    }


def _pool_renders(det: Any, seeds: Sequence[int], n_frames: int) -> MetricsAccumulator:
    from signalsight.sim.dataset import labelled_frames

    acc = MetricsAccumulator()
    for seed in seeds:
        batch: list[Any] = []
        for lf in labelled_frames(seed, "day", split="eval", n_frames=n_frames, fps=5.0):
            batch.append(lf)
            if len(batch) < 4:
                continue
            for f, d in zip(batch, det.detect_batch([b.image for b in batch]), strict=True):
                targets = [o.box_xyxy for o in f.targets]
                acc.add(match_frame(d.xyxy, d.confidence, targets, [o.box_xyxy for o in f.ignored]))
            batch = []
    return acc


def _timed(detect: Callable[[np.ndarray], Any], ms: list[float]) -> Callable[[np.ndarray], Any]:
    """``detect``, appending each call's wall milliseconds to ``ms``."""

    def timed(frame: np.ndarray) -> Any:
        t0 = time.perf_counter()
        out = detect(frame)
        ms.append((time.perf_counter() - t0) * 1000.0)
        return out

    return timed


def run(
    sizes: Iterable[tuple[int, int]],
    dataset: Path,
    val: Path | None,
    render_seeds: Sequence[int],
    render_frames: int,
    floor: float,
    on_row: Callable[[dict[str, Any]], None] = lambda row: None,
) -> list[dict[str, Any]]:
    threshold = create_detector("bundled").score_threshold  # the model card's
    benchmark = load_dataset(dataset)
    rows = []
    for w, h in sizes:
        det = create_detector("bundled", input_width_px=w, input_height_px=h, score_threshold=floor)
        row: dict[str, Any] = {"input": f"{w}x{h}"}
        val_thr = None
        if val is not None:  # as the training chooses its threshold (choose_threshold)
            pooled = load_dataset(val).pooled_matches(det.detect, 32.0)
            val_thr = best_f1_threshold(*pooled.pooled(), pooled.n_targets)[0]
            row["val_f1_threshold"] = round(val_thr, 3)
        timings: list[float] = []
        acc = benchmark.pooled_matches(_timed(det.detect, timings), 32.0)
        row["real"] = operating_points(acc, threshold, val_thr)
        row["median_detect_ms"] = round(statistics.median(timings), 1)
        if render_seeds:
            acc = _pool_renders(det, render_seeds, render_frames)
            row["renders_day"] = operating_points(acc, threshold, val_thr)
        rows.append(row)
        on_row(row)
    return rows


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def table(rows: Sequence[dict[str, Any]], key: str, title: str) -> str:
    lines = [
        f"{title}",
        "",
        f"| input |{' ms/frame |' if key == 'real' else ''} AP50 "
        "| P / R at the card's threshold | P / R at val-F1 threshold"
        " | best R at P >= 0.90 | best P at R >= 0.85 | R at the floor |",
        "|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if key == "real" else ""),
    ]
    for r in rows:
        m = r.get(key)
        if m is None:
            continue
        c, v = m["at_card_threshold"], m["at_val_f1_threshold"]
        ms = f" {r['median_detect_ms']:.1f} |" if key == "real" else ""
        vtxt = "-" if v is None else f"{_fmt(v['precision'])} / {_fmt(v['recall'])}"
        vtxt += "" if v is None else f" ({v['threshold']:.2f})"
        lines.append(
            f"| {r['input']} |{ms} {m['ap50']:.3f} "
            f"| {_fmt(c['precision'])} / {_fmt(c['recall'])} ({c['threshold']:.2f}) | {vtxt} "
            f"| {_fmt(m['best_recall_at_precision_0.90'])} "
            f"| {_fmt(m['best_precision_at_recall_0.85'])} | {_fmt(m['recall_at_floor'])} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="448x256,512x288,640x352,896x512", help="WIDTHxHEIGHT,...")
    p.add_argument("--dataset", type=Path, default=Path("data/real-cameras"))
    p.add_argument(
        "--val",
        type=Path,
        default=Path("data/real-val"),
        help="validation scenes for the F1-best threshold ('' to skip)",
    )
    p.add_argument("--render-seeds", default="0-1", help="evaluation seeds ('' to skip renders)")
    p.add_argument("--render-frames", type=int, default=30, help="frames per camera and seed")
    p.add_argument("--floor", type=float, default=0.05, help="lowest score kept (default 0.05)")
    p.add_argument("--json", type=Path, help="write the rows with the command and versions")
    a = p.parse_args(argv)
    try:
        sizes = parse_sizes(a.sizes)
        seeds = list(parse_seeds(a.render_seeds)) if a.render_seeds else []
        from signalsight.vision.render import check_split

        for s in seeds:
            check_split(s, "eval")
        if not 0.0 < a.floor < 1.0:
            raise ValueError(f"--floor must be in (0, 1), got {a.floor}")
        for path in (a.dataset, a.val):
            if path is not None and str(path) and not Path(path).is_dir():
                raise ValueError(f"expected a labelled dataset folder, got {path}")
        val = a.val if a.val is not None and str(a.val) else None
        rows = run(
            sizes,
            a.dataset,
            val,
            seeds,
            a.render_frames,
            a.floor,
            on_row=lambda r: print(f"  {r['input']} done", file=sys.stderr, flush=True),
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table(rows, "real", f"Real benchmark ({a.dataset}, vehicles >= 32 px, IoU 0.5):"))
    if seeds:
        print()
        print(table(rows, "renders_day", f"Renders, day, evaluation seeds {a.render_seeds}:"))
    if a.json:
        a.json.write_text(
            json.dumps(
                {
                    "command": " ".join(["python", *sys.argv]),
                    "rows": rows,
                    "provenance": provenance(),
                },
                indent=2,
            )
            + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
