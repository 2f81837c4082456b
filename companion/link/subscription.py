"""Bounded subscription queues: a slow consumer loses old messages (counted), never stalls the
reader or grows memory."""

from __future__ import annotations

import asyncio
import collections
import logging
from collections.abc import AsyncIterator, Callable
from typing import TYPE_CHECKING, Any

from companion.link.errors import LinkClosedError, MessageTimeout

if TYPE_CHECKING:   # the link imports this module: the type only
    from companion.link.core import MavLink

__all__ = ["Subscription"]

log = logging.getLogger("companion.link")

_CLOSED = object()


class Subscription:
    """Messages of some types (optionally filtered) in a bounded queue.

    Use ``await sub.get(timeout)``, ``async for msg in sub`` or ``sub.get_nowait()``. When the
    queue is full the oldest message is dropped (``dropped`` counts them) so the reader never
    blocks. Close it (or use it as a context manager) when done.
    """

    def __init__(self, link: MavLink, types: frozenset[str] | None,
                 condition: Callable[[Any], bool] | None, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"subscription maxsize must be >= 1, got {maxsize}")
        self._link = link
        self.types = types
        self.condition = condition
        self.maxsize = maxsize
        self._q: collections.deque[Any] = collections.deque()
        self._waiter: asyncio.Future[None] | None = None
        self.dropped = 0
        self.closed = False

    def _offer(self, msg: Any) -> None:
        if self.closed:
            return
        if self.condition is not None:
            try:
                if not self.condition(msg):
                    return
            except Exception:  # a bad filter must not kill the reader
                self._link.stats.handler_errors += 1
                log.exception("subscription filter raised")
                return
        self._push(msg)

    def _push(self, item: Any) -> None:
        if self.closed:
            return
        if len(self._q) >= self.maxsize:
            self._q.popleft()
            self.dropped += 1
            self._link.stats.queue_overflows += 1
        self._q.append(item)
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def qsize(self) -> int:
        """Messages waiting."""
        return sum(1 for m in self._q if m is not _CLOSED)

    def get_nowait(self) -> Any | None:
        """The oldest waiting message, or None."""
        if self._q and self._q[0] is not _CLOSED:
            return self._q.popleft()
        if self.closed and not self._q:
            raise LinkClosedError("subscription closed")
        return None

    async def get(self, timeout: float | None = None) -> Any:
        """Wait for the next message (at most ``timeout`` s; None = forever).

        Raises :class:`MessageTimeout` or :class:`LinkClosedError`.
        """
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while True:
            if self._q:
                item = self._q.popleft()
                if item is _CLOSED:
                    self._q.appendleft(item)
                    raise LinkClosedError("subscription closed")
                return item
            if self.closed:
                raise LinkClosedError("subscription closed")
            remaining = None if deadline is None else deadline - loop.time()
            if remaining is not None and remaining <= 0:
                raise MessageTimeout(f"no {self._describe()} within {timeout:.3g} s")
            self._waiter = loop.create_future()
            try:
                await asyncio.wait_for(self._waiter, remaining)
            except TimeoutError:
                raise MessageTimeout(f"no {self._describe()} within {timeout:.3g} s") from None
            finally:
                self._waiter = None

    def _describe(self) -> str:
        return "message" if self.types is None else "/".join(sorted(self.types))

    def __aiter__(self) -> AsyncIterator[Any]:
        return self

    async def __anext__(self) -> Any:
        try:
            return await self.get()
        except LinkClosedError:
            raise StopAsyncIteration from None

    def close(self) -> None:
        """Stop receiving; waiters get :class:`LinkClosedError` once the queue is drained."""
        if self.closed:
            return
        self.closed = True
        self._link._unsubscribe(self)
        self._q.append(_CLOSED)
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
