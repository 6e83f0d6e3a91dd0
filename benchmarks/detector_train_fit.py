"""How well the bundled detector fits its own real training frames (a script, not a CI test).

Not an accuracy: these scenes were trained on, which is why ``signalsight evaluate detect``
refuses them for the bundled model. What it tells is where the model's limit lies. A scene it
was trained on and still misses vehicles in is a limit of the model (its size, its input size);
a scene it fits while the benchmark's cameras stay low is a limit of the data (too few cameras to
generalise from). Scored as ``evaluate detect --dataset`` scores (vehicles >= 32 px, IoU 0.5), at
the model card's threshold and at a floor score of 0.05, with ``data/real-val`` (never trained on)
beside them; ``--input WxH`` runs the model at another input size::

    python benchmarks/detector_train_fit.py [DATASET ...] [--input 896x512] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from signalsight.cli.parsing import parse_size
from signalsight.experiments.evaluate.detection_dataset import evaluate_dataset
from signalsight.provenance import provenance
from signalsight.vision.detect import create_detector, load_dataset

ROOT = Path(__file__).resolve().parents[1] / "data"
DEFAULT = (ROOT / "real-train" / "london", ROOT / "real-train" / "singapore", ROOT / "real-val")
FLOOR = 0.05


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("datasets", nargs="*", type=Path, default=list(DEFAULT))
    p.add_argument("--input", help="WIDTHxHEIGHT (multiples of 32; default: the model's own)")
    p.add_argument("--json", action="store_true", help="print JSON with the versions")
    a = p.parse_args(argv)
    size: dict[str, int] = {}
    if a.input:
        try:
            w, h = parse_size(a.input, "--input")
            create_detector("bundled", input_width_px=w, input_height_px=h)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        size = {"input_width_px": w, "input_height_px": h}
    rows = []
    for root in a.datasets:
        if not root.is_dir():
            print(f"error: expected a labelled dataset folder, got {root}", file=sys.stderr)
            return 2
        try:
            dataset = load_dataset(root)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        for label, options in (
            ("card", size),
            (f"floor {FLOOR}", {**size, "score_threshold": FLOOR}),
        ):
            result, _ = evaluate_dataset(
                lambda o=options: create_detector("bundled", **o), dataset, min_height_px=32.0
            )
            every = next(r for r in result if r["scene"] == "all")
            rows.append(
                {
                    "dataset": str(root),
                    "input": a.input or "default",
                    "threshold": label,
                    "targets": every["n_vehicles"],
                    "precision": every["precision"],
                    "recall": every["recall"],
                    "ap50": every["ap50"],
                    "recall_by_kind": every["recall_by_kind"],
                }
            )
    if a.json:
        print(json.dumps({"rows": rows, "provenance": provenance()}, indent=2))
        return 0
    print("| data | threshold | targets | precision | recall | AP50 |")
    print("|---|---|---:|---:|---:|---:|")
    for r in rows:
        path = Path(r["dataset"]).resolve()
        name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        print(
            f"| {name} | {r['threshold']} | {r['targets']} | {r['precision']:.2f} "
            f"| {r['recall']:.2f} | {r['ap50']:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
