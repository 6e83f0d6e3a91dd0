"""docs/architecture.md opens with the package diagram the code's imports give (issue 29)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "architecture_diagram.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120
    )


def test_the_diagram_in_the_docs_is_the_codes():
    done = _run("--check", str(ROOT / "docs" / "architecture.md"))
    assert done.returncode == 0, done.stderr


def test_a_stale_diagram_fails_the_check(tmp_path):
    page = tmp_path / "architecture.md"
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    page.write_text(text.replace("  cli --> serve\n", ""), encoding="utf-8")
    done = _run("--check", str(page))
    assert done.returncode == 1 and "differs from the code's imports" in done.stderr
    assert _run("--write", str(page)).returncode == 0
    assert _run("--check", str(page)).returncode == 0


def test_the_diagram_draws_every_room_and_the_layer_order():
    out = _run().stdout
    for room in ("vision_camera", "vision_count", "vision_render", "experiments_paper", "cli"):
        assert f'  {room}["' in out or f'    {room}["' in out
    assert "vision_count --> vision_camera" in out and "vision_render --> vision_camera" in out
    assert "vision_count --> vision_render" not in out
