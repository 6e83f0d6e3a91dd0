"""The controller watchdog: a controller that raises, answers nonsense or hangs hands the signal
to the guard's fallback plan instead of stalling or crashing the control loop."""

from __future__ import annotations

import concurrent.futures
import time
from collections.abc import Callable
from typing import Any

from signalsight.control.guard import SignalGuard
from signalsight.control.state import HOLD, Decision, SignalState
from signalsight.traffic.measurements import Measurements

__all__ = ["WatchedController"]


class _Late(TimeoutError):
    """The controller missed its deadline (not a ``TimeoutError`` the controller raised)."""


POLL_S = 0.05  # the longest real wait between two looks at the clock while a decision runs


class WatchedController:
    """Wraps a controller so that one that raises, answers nonsense or stops answering hands
    the signal to the guard's fallback instead of stalling or crashing the control loop.

    Args:
        controller: any :class:`~signalsight.control.controllers.Controller`.
        guard: told of every fault (:meth:`SignalGuard.fault`).
        deadline_s: seconds (on ``clock``) a decision may take; ``None`` calls the controller inline
            (a hang then hangs the caller). With a deadline the controller runs in one worker
            thread; a late answer is discarded and, while it is still busy, every tick is a fault.
        clock: the monotonic clock the deadline is measured on (seconds; ``time.monotonic``).
            Tests pass a fake one that they move on, so that only the test decides when a
            decision is late (the wait itself looks at the clock every ``POLL_S`` real seconds).
    """

    def __init__(
        self,
        controller: Any,
        guard: SignalGuard,
        *,
        deadline_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if deadline_s is not None and not deadline_s > 0:
            raise ValueError(f"deadline must be > 0 s or None, got {deadline_s}")
        self.controller = controller
        self.guard = guard
        self.deadline_s = deadline_s
        self.clock = clock
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._busy: concurrent.futures.Future[Any] | None = None

    @property
    def name(self) -> str:
        return str(getattr(self.controller, "name", type(self.controller).__name__))

    def __getattr__(self, item: str) -> Any:
        # history, next_greens_s, mode, ... of the wrapped controller
        return getattr(self.controller, item)

    def reset(self) -> None:
        self.controller.reset()

    @property
    def busy(self) -> bool:
        """Whether a decision is still running (one that missed its deadline: the next tick is a
        fault without a new call)."""
        return self._busy is not None and not self._busy.done()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        try:
            decision = self._call(t_s, measurements, state)
        except _Late as exc:
            self.guard.fault(t_s, f"controller {self.name!r} did not answer: {exc}")
            return HOLD
        except Exception as exc:  # any failure of a controller must not reach the lights
            self.guard.fault(t_s, f"controller {self.name!r} raised {type(exc).__name__}: {exc}")
            return HOLD
        if not isinstance(decision, Decision):
            self.guard.fault(
                t_s, f"controller {self.name!r} answered {decision!r}, expected a Decision"
            )
            return HOLD
        return decision

    def _call(self, t_s: float, measurements: Measurements, state: SignalState) -> Any:
        if self.deadline_s is None:
            return self.controller.decide(t_s, measurements, state)
        if self.busy:
            raise _Late(f"still busy with an earlier decision (> {self.deadline_s} s)")
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="controller")
        started = self.clock()  # before the call: a controller that moves a fake clock is late
        self._busy = busy = self._pool.submit(self.controller.decide, t_s, measurements, state)
        while not busy.done():
            left = self.deadline_s - (self.clock() - started)
            if left <= 0:
                raise _Late(f"no decision within {self.deadline_s} s")
            concurrent.futures.wait([busy], timeout=min(left, POLL_S))
        return busy.result()
