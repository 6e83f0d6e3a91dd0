import threading
import time

import cv2
import numpy as np
import pytest

from signalsight.vision.stream import FrameSource, is_stream


class FakeCapture:
    """A capture with ``n`` frames; ``hang_at`` makes that read block until ``release_event``."""

    def __init__(
        self, n=5, *, opened=True, hang_at=None, release_event=None, fps=5.0, fail_at=None
    ):
        self.n, self.opened, self.hang_at, self.fps, self.fail_at = n, opened, hang_at, fps, fail_at
        self.release_event = release_event
        self.k = 0

    def isOpened(self):
        return self.opened

    def read(self):
        if self.hang_at is not None and self.k == self.hang_at:
            self.release_event.wait(30)
            return False, None
        if self.fail_at is not None and self.k == self.fail_at:
            return False, None
        if self.k >= self.n:
            return False, None
        self.k += 1
        return True, np.full((4, 6, 3), self.k, np.uint8)

    def get(self, prop):
        return {cv2.CAP_PROP_FPS: self.fps, cv2.CAP_PROP_FRAME_COUNT: self.n}.get(prop, 0.0)

    def set(self, prop, value):
        if prop == cv2.CAP_PROP_POS_FRAMES:
            self.k = int(value)
        return True

    def release(self):
        pass


def video(tmp_path, n=6, fps=5.0):
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (32, 24))
    for k in range(n):
        w.write(np.full((24, 32, 3), 20 * k, np.uint8))
    w.release()
    return path


def test_file_ends_cleanly_with_frame_times(tmp_path):
    frames = list(FrameSource(video(tmp_path, n=6, fps=5.0)))
    assert [f.index for f in frames] == list(range(6))
    np.testing.assert_allclose([f.t_s for f in frames], [k / 5.0 for k in range(6)])


def test_every_keeps_every_kth_frame(tmp_path):
    src = FrameSource(video(tmp_path, n=6, fps=10.0), every=2)
    assert [f.index for f in src] == [0, 2, 4] and src.fps == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("content", "error", "match"),
    [
        pytest.param(b"", ValueError, "empty", id="zero-length"),
        pytest.param(b"this is not a video" * 50, ValueError, "cannot decode", id="unreadable"),
    ],
)
def test_bad_files(tmp_path, content, error, match):
    path = tmp_path / "bad.mp4"
    path.write_bytes(content)
    with pytest.raises(error, match=match):
        list(FrameSource(path))


def test_missing_file(tmp_path):
    with pytest.raises(OSError, match="not found"):
        FrameSource(tmp_path / "none.mp4")


def test_unreachable_stream_gives_up_after_retries():
    calls = []

    def factory(src):
        calls.append(src)
        return FakeCapture(opened=False)

    with pytest.raises(OSError, match="unreachable after 3 retries"):
        FrameSource("rtsp://camera/1", max_retries=3, backoff_s=0.001, capture_factory=factory)
    assert len(calls) == 4  # the first open and three retries


def test_stream_drop_reconnects():
    caps = [FakeCapture(n=3), FakeCapture(n=2)]

    def factory(src):
        return caps.pop(0) if caps else FakeCapture(opened=False)

    src = FrameSource("rtsp://camera/1", max_retries=2, backoff_s=0.001, capture_factory=factory)
    got = []
    with pytest.raises(OSError, match="unreachable"):
        for f in src:
            got.append(int(f.image[0, 0, 0]))
    assert got == [1, 2, 3, 1, 2] and src.reconnects == 1


def test_watchdog_notices_a_hanging_read_and_reconnects():
    release = threading.Event()
    caps = [FakeCapture(n=10, hang_at=2, release_event=release), FakeCapture(n=3)]

    def factory(src):
        return caps.pop(0) if caps else FakeCapture(opened=False)

    src = FrameSource(
        "rtsp://camera/1",
        read_timeout_s=0.3,
        max_retries=1,
        backoff_s=0.001,
        capture_factory=factory,
    )
    got, t0 = [], time.monotonic()
    try:
        with pytest.raises(OSError):
            for f in src:
                got.append(int(f.image[0, 0, 0]))
    finally:
        release.set()
    assert got == [1, 2, 1, 2, 3]
    assert time.monotonic() - t0 < 5.0


def test_file_hang_resumes_where_it_stopped(tmp_path):
    path = tmp_path / "fake.mp4"
    path.write_bytes(b"x")
    release = threading.Event()
    caps = [FakeCapture(n=5, hang_at=2, release_event=release), FakeCapture(n=5)]
    src = FrameSource(
        path,
        read_timeout_s=0.3,
        max_retries=1,
        backoff_s=0.001,
        capture_factory=lambda s: caps.pop(0),
    )
    try:
        got = [int(f.image[0, 0, 0]) for f in src]
    finally:
        release.set()
    assert got == [1, 2, 3, 4, 5]


def test_is_stream_and_bad_parameters(tmp_path):
    assert is_stream("http://x/y.mjpg") and not is_stream(tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="fps"):
        FrameSource(video(tmp_path), fps=0.0)
    with pytest.raises(ValueError, match="every"):
        FrameSource(video(tmp_path), every=0)
