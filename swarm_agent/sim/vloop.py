"""Virtual time for asyncio: a loop whose clock jumps to the next timer.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextvars
import heapq
import itertools
import selectors
import time
from collections.abc import Awaitable, Callable, Coroutine
from concurrent.futures import Executor
from typing import Any, TypeVar, TypeVarTuple

_T = TypeVar("_T")
_Ts = TypeVarTuple("_Ts")

#: As asyncio: purge cancelled timers once they are this share of a heap this large.
_PURGE_MIN_TIMERS = 100
_PURGE_FRACTION = 0.5
#: As asyncio's ``MAXIMUM_SELECT_TIMEOUT`` (a real wait longer than this is split).
_MAX_REAL_WAIT_S = 24 * 3600.0


class _Handle(asyncio.Handle):
    """``asyncio.Handle`` without the debug-mode bookkeeping in ``__init__``."""

    __slots__ = ()

    def __init__(
        self,
        callback: Callable[..., object],
        args: tuple[Any, ...],
        loop: asyncio.AbstractEventLoop,
        context: contextvars.Context | None,
    ) -> None:
        self._context = context if context is not None else contextvars.copy_context()
        self._loop = loop
        self._callback = callback
        self._args = args
        self._cancelled = False
        self._repr = None
        self._source_traceback = None


class _Timer(asyncio.TimerHandle):
    """``asyncio.TimerHandle`` with a one-frame ``__init__`` and ``cancel``."""

    __slots__ = ()
    _scheduled: bool  # a slot of TimerHandle's that typeshed leaves out

    def __init__(
        self,
        when: float,
        callback: Callable[..., object],
        args: tuple[Any, ...],
        loop: VirtualTimeEventLoop,
        context: contextvars.Context | None,
    ) -> None:
        self._context = context if context is not None else contextvars.copy_context()
        self._loop: VirtualTimeEventLoop = loop
        self._callback = callback
        self._args = args
        self._cancelled = False
        self._repr = None
        self._source_traceback = None
        self._when = when
        self._scheduled = True

    def cancel(self) -> None:
        if not self._cancelled:
            if self._scheduled:
                self._loop._timer_cancelled_count += 1
            self._cancelled = True
            self._callback = None  # type: ignore[assignment]
            self._args = None  # type: ignore[assignment]


class _VirtualSelector(selectors.DefaultSelector):
    """The platform selector, with waiting replaced by jumping the virtual clock."""

    def __init__(self, loop: VirtualTimeEventLoop) -> None:
        super().__init__()
        self._vloop = loop
        #: The selector's registrations (the wake-up pipe is always one of them).
        self.keys: dict[int, selectors.SelectorKey] = self._fd_to_key  # type: ignore[attr-defined]

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        loop = self._vloop
        if timeout is not None and not loop._pending_jobs and len(self.keys) <= 1:
            # Nothing but the loop's own wake-up pipe is registered: no outside I/O can
            # be ready (a thread's or signal's wake-up also queues a callback, which
            # the loop runs anyway), so skip the system call.
            loop._now += timeout
            return []
        ready: list[tuple[selectors.SelectorKey, int]] = super().select(0)
        if ready or timeout == 0:
            return ready
        if loop._pending_jobs or timeout is None:
            # Something outside the loop (a worker thread, a peer) must act: wait
            # for it for real, and let virtual time pass as much as real time did.
            t0 = time.perf_counter()
            ready = super().select(timeout)
            waited = time.perf_counter() - t0
            if timeout is not None:
                waited = min(waited, timeout)
            loop._now += waited
            return ready
        loop._now += timeout
        return []


class VirtualTimeEventLoop(asyncio.SelectorEventLoop):
    """An asyncio loop on a virtual clock that starts at ``start`` seconds."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self._pending_jobs = 0
        self._timers: list[tuple[float, int, _Timer]] = []
        self._timer_cancelled_count: int = 0
        self._seq = itertools.count()
        super().__init__(selector=_VirtualSelector(self))

    def time(self) -> float:
        return self._now

    # -- lean scheduling (asyncio's own in debug mode) ---------------------------------
    def call_soon(
        self,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: contextvars.Context | None = None,
    ) -> asyncio.Handle:
        if self._debug or self._closed:  # type: ignore[attr-defined]
            return super().call_soon(callback, *args, context=context)
        handle = _Handle(callback, args, self, context)
        self._ready.append(handle)  # type: ignore[attr-defined]
        return handle

    def call_later(
        self,
        delay: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: contextvars.Context | None = None,
    ) -> asyncio.TimerHandle:
        if delay is None:
            raise TypeError("delay must not be None")
        return self.call_at(self._now + delay, callback, *args, context=context)

    def call_at(
        self,
        when: float,
        callback: Callable[[*_Ts], object],
        *args: *_Ts,
        context: contextvars.Context | None = None,
    ) -> asyncio.TimerHandle:
        if self._debug or self._closed or when is None:  # type: ignore[attr-defined]
            return super().call_at(when, callback, *args, context=context)
        timer = _Timer(when, callback, args, self, context)
        heapq.heappush(self._timers, (when, next(self._seq), timer))
        return timer

    def set_debug(self, enabled: bool) -> None:
        super().set_debug(enabled)
        if enabled and self._timers:
            # From now on asyncio's own loop runs: hand it the timers set so far.
            scheduled: list[asyncio.TimerHandle] = self._scheduled  # type: ignore[attr-defined]
            for _, _, timer in self._timers:
                heapq.heappush(scheduled, timer)
            self._timers.clear()

    def close(self) -> None:
        self._timers.clear()
        super().close()

    def _run_once(self) -> None:
        if self._debug:  # type: ignore[attr-defined]
            super()._run_once()  # type: ignore[misc]
            return
        timers = self._timers
        ready = self._ready  # type: ignore[attr-defined]
        count = len(timers)
        if count > _PURGE_MIN_TIMERS and self._timer_cancelled_count > _PURGE_FRACTION * count:
            kept = []
            for entry in timers:
                if entry[2]._cancelled:
                    entry[2]._scheduled = False
                else:
                    kept.append(entry)
            heapq.heapify(kept)
            timers[:] = kept
            self._timer_cancelled_count = 0
        else:
            while timers and timers[0][2]._cancelled:
                self._timer_cancelled_count -= 1
                heapq.heappop(timers)[2]._scheduled = False

        if ready or self._stopping:  # type: ignore[attr-defined]
            timeout: float | None = 0.0
        elif timers:
            timeout = min(max(0.0, timers[0][0] - self._now), _MAX_REAL_WAIT_S)
        else:
            timeout = None
        selector: _VirtualSelector = self._selector  # type: ignore[attr-defined]
        # Only the wake-up pipe registered: no outside I/O to poll for (see the selector).
        io = len(selector.keys) > 1
        if io or timeout != 0.0:
            events = selector.select(timeout)
            if events:
                self._process_events(events)  # type: ignore[attr-defined]

        end = self._now + self._clock_resolution  # type: ignore[attr-defined]
        popleft = ready.popleft
        while True:
            while timers and timers[0][0] < end:
                timer = heapq.heappop(timers)[2]
                timer._scheduled = False
                ready.append(timer)
            for _ in range(len(ready)):
                handle = popleft()
                if handle._cancelled:
                    continue
                try:
                    handle._context.run(handle._callback, *handle._args)
                except (SystemExit, KeyboardInterrupt):
                    raise
                except BaseException as exc:
                    self.call_exception_handler(
                        {
                            "message": f"Exception in callback {handle._callback!r}",
                            "exception": exc,
                            "handle": handle,
                        }
                    )
            handle = None  # break cycles through the traceback, as asyncio does
            # Without outside I/O nothing is lost by running what those callbacks made
            # ready at this same instant now, rather than one loop iteration later.
            if not ready or io or self._stopping:  # type: ignore[attr-defined]
                return

    def run_in_executor(
        self, executor: Executor | None, func: Callable[[*_Ts], _T], *args: *_Ts
    ) -> asyncio.Future[_T]:
        future = super().run_in_executor(executor, func, *args)
        self._pending_jobs += 1

        def done(_: asyncio.Future[_T]) -> None:
            self._pending_jobs -= 1

        future.add_done_callback(done)
        return future


def run_virtual(
    main: Coroutine[Any, Any, _T] | Callable[[], Awaitable[_T]],
    *,
    realtime: bool = False,
    debug: bool | None = None,
) -> _T:
    """Run ``main`` to completion on a fresh ``VirtualTimeEventLoop`` (or a normal
    loop when ``realtime``) and return its result, like ``asyncio.run``."""
    coro: Coroutine[Any, Any, _T]
    if callable(main):
        produced = main()
        if not isinstance(produced, Coroutine):
            raise TypeError("run_virtual: main() must return a coroutine")
        coro = produced
    else:
        coro = main
    factory: Callable[[], asyncio.AbstractEventLoop] | None = (
        None if realtime else VirtualTimeEventLoop
    )
    with asyncio.Runner(debug=debug, loop_factory=factory) as runner:
        return runner.run(coro)
