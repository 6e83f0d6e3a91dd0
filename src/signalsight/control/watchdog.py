"""The controller watchdog: a controller that raises, answers nonsense or hangs hands the signal
to the guard's fallback plan instead of stalling or crashing the control loop."""

from __future__ import annotations

import concurrent.futures
from typing import Any

from signalsight.control.guard import SignalGuard
from signalsight.control.state import HOLD, Decision, SignalState
from signalsight.traffic.measurements import Measurements

__all__ = ["WatchedController"]


class WatchedController:
    """Wraps a controller so that one that raises, answers nonsense or stops answering hands
    the signal to the guard's fallback instead of stalling or crashing the control loop.

    Args:
        controller: any :class:`~signalsight.control.controllers.Controller`.
        guard: told of every fault (:meth:`SignalGuard.fault`).
        deadline_s: wall-clock seconds a decision may take; ``None`` calls the controller inline
            (a hang then hangs the caller). With a deadline the controller runs in one worker
            thread; a late answer is discarded and, while it is still busy, every tick is a fault.
    """

    def __init__(
        self, controller: Any, guard: SignalGuard, *, deadline_s: float | None = None
    ) -> None:
        if deadline_s is not None and not deadline_s > 0:
            raise ValueError(f"deadline must be > 0 s or None, got {deadline_s}")
        self.controller = controller
        self.guard = guard
        self.deadline_s = deadline_s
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

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        try:
            decision = self._call(t_s, measurements, state)
        except TimeoutError as exc:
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
        if self._busy is not None and not self._busy.done():
            raise TimeoutError(f"still busy with an earlier decision (> {self.deadline_s} s)")
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="controller")
        self._busy = self._pool.submit(self.controller.decide, t_s, measurements, state)
        try:
            return self._busy.result(timeout=self.deadline_s)
        except concurrent.futures.TimeoutError:
            raise TimeoutError(f"no decision within {self.deadline_s} s") from None
