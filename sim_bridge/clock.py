"""Virtual-time asyncio event loops: lockstep (as fast as the machine allows) and scaled real time.

Every part of the simulation takes its time from ``asyncio.get_running_loop().time()`` and waits
with ``asyncio.sleep``; which loop runs the coroutine decides how simulated time relates to wall
time:

- :func:`run_lockstep`: the loop's clock only moves when the loop has nothing to do. When no
  callback is ready and no file descriptor is ready (polled with timeout 0), the clock jumps to the
  next scheduled timer. Loopback UDP/TCP sockets keep working, so pymavlink peers that talk to each
  other over 127.0.0.1 inside the same loop see their datagrams in simulated order. While work runs
  in the loop's executor (``asyncio.to_thread``, ``run_in_executor``, blocking ``getaddrinfo``),
  the loop waits for it in real time and advances its clock by the wall time that passed, because a
  thread's progress cannot be jumped over. Threads started by other means are not lockstep.
- :func:`run_realtime`: the clock is wall time scaled by ``speedup`` (2.0 = twice as fast as real
  time). Selector timeouts are divided by ``speedup``.

Both clocks start at 0.0 s, so the same scenario sees the same timestamps in both.
"""

from __future__ import annotations

import asyncio
import math
import selectors
import time
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

__all__ = [
    "RealtimeLoop",
    "VirtualTimeLoop",
    "run_lockstep",
    "run_realtime",
]

T = TypeVar("T")


class _ClockSelector:
    """Wraps the loop's real selector; decides how long a wait takes in wall and loop time."""

    def __init__(self, inner: selectors.BaseSelector, loop: _ClockMixin):
        self._inner = inner
        self._loop = loop

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        """The loop's poll: how long it really waits is the clock's decision."""
        return self._loop._clock_select(self._inner, timeout)

    def __getattr__(self, name: str) -> Any:
        # register / unregister / modify / get_key / get_map / close go to the real selector
        return getattr(self._inner, name)


class _ClockMixin:
    """Shared parts of the two loops: the wrapped selector and executor bookkeeping."""

    _executor_pending: int

    def _install_clock(self) -> None:
        self._executor_pending = 0
        self._selector = _ClockSelector(self._selector, self)  # type: ignore[attr-defined]

    def run_in_executor(self, executor: Any, func: Callable[..., T], *args: Any
                        ) -> asyncio.Future[T]:
        """As asyncio's, counting the pending jobs so the clock waits for them in real time."""
        fut = super().run_in_executor(executor, func, *args)  # type: ignore[misc]
        self._executor_pending += 1

        def _done(_f: asyncio.Future[T]) -> None:
            self._executor_pending -= 1

        fut.add_done_callback(_done)
        return fut

    def _clock_select(self, inner: selectors.BaseSelector, timeout: float | None
                      ) -> list[tuple[selectors.SelectorKey, int]]:
        raise NotImplementedError


class VirtualTimeLoop(_ClockMixin, asyncio.SelectorEventLoop):
    """Lockstep loop: ``time()`` is virtual (s, from 0) and jumps to the next timer when idle."""

    def __init__(self, start_time: float = 0.0) -> None:
        super().__init__()
        self._vtime = float(start_time)
        self._install_clock()

    def time(self) -> float:
        """Virtual time in s."""
        return self._vtime

    def quiet_until(self) -> float:
        """Loop time (s) until which nothing else can run: now if a callback is ready, an fd is
        ready or executor work is pending, else the next timer's deadline (inf if none).

        A task that owns a periodic computation (the world's physics) may do all its periods
        up to this time in one go: no other callback could have run in between anyway."""
        if self._ready or self._executor_pending:  # type: ignore[attr-defined]
            return self._vtime
        scheduled = self._scheduled  # type: ignore[attr-defined]
        if scheduled and scheduled[0]._cancelled:
            # cancelled heads are dropped lazily by the loop: look past them
            when = min((h._when for h in scheduled if not h._cancelled), default=math.inf)
        else:
            when = scheduled[0]._when if scheduled else math.inf
        if self._selector._inner.select(0):  # type: ignore[attr-defined]
            return self._vtime
        return when

    def _clock_select(self, inner: selectors.BaseSelector, timeout: float | None
                      ) -> list[tuple[selectors.SelectorKey, int]]:
        events = inner.select(0)
        if events or timeout == 0:
            return events
        if self._executor_pending > 0 or timeout is None:
            # Something outside the loop (an executor thread, or a peer in another thread or
            # process when nothing is scheduled) must make progress: wait for it in wall time.
            t0 = time.monotonic()
            events = inner.select(timeout)
            waited = time.monotonic() - t0
            if timeout is not None:
                waited = timeout if not events else min(waited, timeout)
            self._vtime += waited
            return events
        # Idle: jump straight to the next timer (exactly onto its deadline, so it fires now).
        target = self._vtime + timeout
        scheduled = self._scheduled  # type: ignore[attr-defined]
        if scheduled:
            target = min(target, scheduled[0]._when)
        self._vtime = max(self._vtime, target)
        return events


class RealtimeLoop(_ClockMixin, asyncio.SelectorEventLoop):
    """Real-time loop whose clock runs ``speedup`` times faster than wall time (s, from 0)."""

    def __init__(self, speedup: float = 1.0, start_time: float = 0.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup!r}")
        super().__init__()
        self.speedup = float(speedup)
        self._t0_wall = time.monotonic()
        self._t0_sim = float(start_time)
        self._install_clock()

    def time(self) -> float:
        """Scaled time in s: start_time + speedup · (wall seconds since the loop was made)."""
        return self._t0_sim + (time.monotonic() - self._t0_wall) * self.speedup

    def _clock_select(self, inner: selectors.BaseSelector, timeout: float | None
                      ) -> list[tuple[selectors.SelectorKey, int]]:
        return inner.select(None if timeout is None else timeout / self.speedup)


def _run(coro: Coroutine[Any, Any, T], factory: Callable[[], asyncio.AbstractEventLoop]) -> T:
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(coro)


def run_lockstep(coro: Coroutine[Any, Any, T], *, start_time: float = 0.0) -> T:
    """Run ``coro`` to completion on a fresh :class:`VirtualTimeLoop` and return its result.

    Simulated time (s) starts at ``start_time`` and advances only when the loop is idle, so
    ``await asyncio.sleep(3600)`` returns after microseconds of wall time. Like ``asyncio.run``:
    remaining tasks are cancelled and the loop is closed afterwards.
    """
    return _run(coro, lambda: VirtualTimeLoop(start_time))


def run_realtime(coro: Coroutine[Any, Any, T], speedup: float = 1.0, *,
                 start_time: float = 0.0) -> T:
    """Run ``coro`` on a :class:`RealtimeLoop` whose clock runs ``speedup`` × wall time.

    ``speedup`` > 0 (1.0 = real time, for interactive use with QGroundControl or MAVProxy).
    """
    if not speedup > 0:
        raise ValueError(f"speedup must be > 0, got {speedup!r}")
    return _run(coro, lambda: RealtimeLoop(speedup, start_time))
