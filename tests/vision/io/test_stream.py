import threading

import cv2
import numpy as np
import pytest

from signalsight.vision.io import FrameSource, is_stream


class FakeClock:
    """A monotonic clock that moves only when told to."""

    def __init__(self):
        self.now = 50.0

    def __call__(self):
        return self.now


class FakeCapture:
    """A capture with ``n`` frames; ``hang_at`` makes that read move ``clock`` on by ``hang_s``
    and block until ``release_event`` (then fail, or with ``resume`` return its frame after
    all); ``frame_s`` moves ``clock`` on by that much per read."""

    def __init__(
        self,
        n=5,
        *,
        opened=True,
        hang_at=None,
        release_event=None,
        fps=5.0,
        fail_at=None,
        clock=None,
        hang_s=0.0,
        frame_s=0.0,
        resume=False,
    ):
        self.n, self.opened, self.hang_at, self.fps, self.fail_at = n, opened, hang_at, fps, fail_at
        self.release_event = release_event
        self.clock, self.hang_s, self.frame_s, self.resume = clock, hang_s, frame_s, resume
        self.k = 0
        self.hanging = False

    def isOpened(self):
        return self.opened

    def read(self):
        if self.hang_at is not None and self.k == self.hang_at:
            self.hanging = True
            if self.clock is not None:
                self.clock.now += self.hang_s
            self.release_event.wait(30)
            self.hanging = False
            if not self.resume:
                return False, None
            self.hang_at = None
        elif self.clock is not None:
            self.clock.now += self.frame_s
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


def test_stream_frames_are_timed_by_the_clock_from_the_first_frame():
    clock = FakeClock()
    src = FrameSource(
        "rtsp://camera/1",
        max_retries=0,
        capture_factory=lambda s: FakeCapture(n=4, clock=clock, frame_s=0.25),
        clock=clock,
    )
    times = []
    with pytest.raises(OSError, match="unreachable"):
        for f in src:
            times.append(f.t_s)
    assert times == [0.0, 0.25, 0.5, 0.75] and np.isnan(src.source_fps)


def test_reconnect_backs_off_doubling_up_to_the_maximum():
    waits = []
    with pytest.raises(OSError, match="unreachable after 5 retries"):
        FrameSource(
            "rtsp://camera/1",
            max_retries=5,
            backoff_s=0.5,
            backoff_max_s=3.0,
            capture_factory=lambda s: FakeCapture(opened=False),
            sleep=waits.append,
        )
    assert waits == [0.5, 1.0, 2.0, 3.0, 3.0]


def test_watchdog_notices_a_hanging_read_and_reconnects():
    release = threading.Event()
    clock = FakeClock()
    hung = FakeCapture(n=10, hang_at=2, release_event=release, clock=clock, hang_s=1.0)
    caps = [hung, FakeCapture(n=3)]

    def factory(src):
        return caps.pop(0) if caps else FakeCapture(opened=False)

    src = FrameSource(
        "rtsp://camera/1",
        read_timeout_s=0.3,
        max_retries=1,
        backoff_s=0.001,
        capture_factory=factory,
        clock=clock,
    )
    got = []
    try:
        with pytest.raises(OSError):
            for f in src:
                got.append(int(f.image[0, 0, 0]))
        assert hung.hanging  # the consumer went on while that read still hung
    finally:
        release.set()
    assert got == [1, 2, 1, 2, 3] and src.reconnects == 1


def test_watchdog_waits_out_a_read_shorter_than_the_timeout():
    """A read that has taken 0.29 s of a 0.3 s timeout is not abandoned, however long it takes
    on the wall clock (here: until the consumer has looked at the clock several times)."""
    release = threading.Event()
    clock = FakeClock()
    slow = FakeCapture(n=4, hang_at=2, release_event=release, clock=clock, hang_s=0.29, resume=True)
    looks = []

    def counting_clock():
        looks.append(clock.now)
        if len(looks) > 12:  # the consumer kept looking: let the read return its frame
            release.set()
        return clock()

    src = FrameSource(
        "rtsp://camera/1",
        read_timeout_s=0.3,
        max_retries=0,
        capture_factory=lambda s: slow,
        clock=counting_clock,
    )
    got = []
    try:
        with pytest.raises(OSError, match="unreachable"):
            for f in src:
                got.append(int(f.image[0, 0, 0]))
    finally:
        release.set()
    assert got == [1, 2, 3, 4] and src.reconnects == 0


def test_file_hang_resumes_where_it_stopped(tmp_path):
    path = tmp_path / "fake.mp4"
    path.write_bytes(b"x")
    release = threading.Event()
    clock = FakeClock()
    caps = [
        FakeCapture(n=5, hang_at=2, release_event=release, clock=clock, hang_s=1.0),
        FakeCapture(n=5),
    ]
    src = FrameSource(
        path,
        read_timeout_s=0.3,
        max_retries=1,
        backoff_s=0.001,
        capture_factory=lambda s: caps.pop(0),
        clock=clock,
    )
    try:
        got = [(f.index, int(f.image[0, 0, 0]), f.t_s) for f in src]
    finally:
        release.set()
    assert got == [(k, k + 1, k / 5.0) for k in range(5)]  # file times: index / fps


def test_is_stream_and_bad_parameters(tmp_path):
    assert is_stream("http://x/y.mjpg") and not is_stream(tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="fps"):
        FrameSource(video(tmp_path), fps=0.0)
    with pytest.raises(ValueError, match="every"):
        FrameSource(video(tmp_path), every=0)
