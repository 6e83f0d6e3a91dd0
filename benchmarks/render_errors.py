"""What the bundled detector's errors on our renders are (a script, not a CI test).

The same matching as ``signalsight evaluate detect`` (IoU 0.5, greedy by score; a detection on an
ignore box — a vehicle under 50 % visible or under the 1/45 height rule — or half inside one is
neither right nor wrong). Each false positive is put in the first class it fits:

- ``duplicate``: IoU >= 0.5 with a target another detection took;
- ``loose``: IoU 0.2-0.5 with a target (a real vehicle, the box off by more than IoU allows);
- ``near ignored``: IoU 0.2-0.5 with an ignored vehicle (a real vehicle that is not a target);
- ``background``: none of these.

Each missed target is counted by its height. Day, evaluation seeds only::

    python benchmarks/render_errors.py [--input 640x352] [--threshold 0.4] [--seeds 0-1]
        [--frames 30]
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from collections.abc import Sequence

import numpy as np

from signalsight.cli.parsing import parse_seeds, parse_size
from signalsight.provenance import provenance
from signalsight.vision.detect import box_iou, create_detector, match_frame


def classify(
    det_xyxy: np.ndarray, conf: np.ndarray, targets: np.ndarray, ignored: np.ndarray
) -> tuple[collections.Counter[str], np.ndarray]:
    """The false positives of one frame by class, and which targets were found."""
    m = match_frame(det_xyxy, conf, targets, ignored)
    assert m.fp_index is not None and m.target_found is not None
    fp = np.asarray(det_xyxy, float).reshape(-1, 4)[m.fp_index]
    iou = box_iou(fp, targets).max(axis=1, initial=0.0)
    iou_ign = box_iou(fp, ignored).max(axis=1, initial=0.0)
    out: collections.Counter[str] = collections.Counter()
    for best, best_ign in zip(iou, iou_ign, strict=True):
        if best >= 0.5:
            out["duplicate"] += 1
        elif best >= 0.2:
            out["loose"] += 1
        elif best_ign >= 0.2:
            out["near ignored"] += 1
        else:
            out["background"] += 1
    return out, m.target_found


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--input", default="640x352", help="WIDTHxHEIGHT (multiples of 32)")
    p.add_argument("--threshold", type=float, default=0.4)
    p.add_argument("--seeds", default="0-1", help="evaluation seeds, A-B or A,B,...")
    p.add_argument("--frames", type=int, default=30, help="frames per camera and seed")
    p.add_argument("--json", action="store_true", help="print JSON with the versions")
    a = p.parse_args(argv)
    try:
        w, h = parse_size(a.input, "--input")
        seeds = parse_seeds(a.seeds)
        from signalsight.vision.render import check_split

        for s in seeds:
            check_split(s, "eval")
        det = create_detector(
            "bundled", input_width_px=w, input_height_px=h, score_threshold=a.threshold
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from signalsight.sim.dataset import labelled_frames

    fp: collections.Counter[str] = collections.Counter()
    missed: collections.Counter[str] = collections.Counter()
    n_targets = n_found = 0
    for seed in seeds:
        for lf in labelled_frames(seed, "day", split="eval", n_frames=a.frames, fps=5.0):
            d = det.detect(lf.image)
            tgt = np.array([o.box_xyxy for o in lf.targets], float).reshape(-1, 4)
            ign = np.array([o.box_xyxy for o in lf.ignored], float).reshape(-1, 4)
            frame_fp, taken = classify(d.xyxy, d.confidence, tgt, ign)
            fp.update(frame_fp)
            n_targets += len(tgt)
            n_found += int(taken.sum())
            for box in tgt[~taken]:
                height = box[3] - box[1]
                missed["< 16 px" if height < 16 else "16-32 px" if height < 32 else ">= 32 px"] += 1
    result = {
        "input": f"{w}x{h}",
        "threshold": a.threshold,
        "seeds": seeds,
        "frames_per_camera": a.frames,
        "targets": n_targets,
        "found": n_found,
        "false_positives": dict(fp),
        "missed_by_height": dict(missed),
    }
    if a.json:
        result["provenance"] = provenance()
        print(json.dumps(result, indent=2))
        return 0
    print(f"{a.input} at {a.threshold}: {n_found} of {n_targets} targets found")
    print(
        f"false positives {sum(fp.values())}: " + ", ".join(f"{k} {v}" for k, v in fp.most_common())
    )
    print(f"missed {sum(missed.values())}: " + ", ".join(f"{k} {v}" for k, v in missed.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
