"""The serve configuration ``render --camera all`` writes is one ``serve`` reads (issue 29 moved
its writer out of ``serve/``, so that ``experiments`` never imports ``serve``)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from signalsight.control.junction import ConflictMatrix, Junction
from signalsight.experiments.commands.camera_toml import cameras_config_toml
from signalsight.serve.config import config_from_mapping
from signalsight.vision.count import LaneSectors


def _square(y: float) -> tuple[tuple[float, float], ...]:
    return ((0, y), (100, y), (100, y + 50), (0, y + 50))


def _cameras() -> list:
    return [
        (
            name,
            f"{name}.mp4",
            320,
            180,
            [(f"{name}_0", LaneSectors(f"{name}_0", _square(0), _square(50)))],
        )
        for name in ("a", "b")
    ]


def _junction() -> Junction:
    return Junction.from_link_stages(
        [0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4, 2, link_lanes=("a_0", "b_0")
    )


def test_the_written_configuration_passes_serves_check():
    text = cameras_config_toml("x", _junction(), _cameras(), fixed_greens_s=(20.0, 25.0))
    cfg = config_from_mapping(tomllib.loads(text), base=Path("."))
    assert cfg.junction.lanes == ("a_0", "b_0")
    assert cfg.fixed_greens_s == (20.0, 25.0)
    assert [c.name for c in cfg.cameras] == ["a", "b"]


def test_calibrated_cameras_keep_their_pixel_sectors_as_comments():
    text = cameras_config_toml(
        "x",
        _junction(),
        _cameras(),
        calibrations={"a": "a_camera.toml", "b": "b_camera.toml"},
        calibrated={"a_0": "n_in", "b_0": "s_in"},
    )
    data = tomllib.loads(text)
    assert [c["calibration"] for c in data["cameras"]] == ["a_camera.toml", "b_camera.toml"]
    assert "# sector1" in text or "# sector" in text
