"""Virtual time for asyncio: a loop whose clock jumps to the next timer.

``VirtualTimeEventLoop`` is a ``SelectorEventLoop`` whose ``time()`` is a virtual
clock. Whenever the loop would block in ``select`` waiting for its next timer, the
selector first polls the real file descriptors without waiting (``select(0)``); if
nothing is ready it advances the virtual clock by the timeout and returns at once.
So sleeping costs no wall time, timers fire in exactly the order and at exactly the
virtual times they would in real time, and a run is deterministic: the same
program (without outside I/O) gives the same interleaving on every machine,
however loaded.

Real I/O still works: sockets and pipes that are ready are served as usual (an
in-process UDP or TCP exchange over loopback is ready by the next poll). What
virtual time cannot do is wait for something outside the loop that takes real
time — another process, or a worker thread (``run_in_executor``). While executor
jobs are pending the loop therefore waits in real time, advancing the virtual clock
by the real time waited; and with no timer at all it blocks until I/O arrives,
exactly like a normal loop.

``looptime`` (a pytest plugin with the same idea) was considered: its loop spins
dozens of no-op iterations before every jump and is built around test fixtures;
this one is a few dozen lines and has no such cost. May import only the standard
library.
"""

from __future__ import annotations

import asyncio
import selectors
import time
from collections.abc import Awaitable, Callable, Coroutine
from concurrent.futures import Executor
from typing import Any, TypeVar, TypeVarTuple

_T = TypeVar("_T")
_Ts = TypeVarTuple("_Ts")


class _VirtualSelector(selectors.DefaultSelector):
    """The platform selector, with waiting replaced by jumping the virtual clock."""

    def __init__(self, loop: VirtualTimeEventLoop) -> None:
        super().__init__()
        self._vloop = loop

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        ready: list[tuple[selectors.SelectorKey, int]] = super().select(0)
        if ready or timeout == 0:
            return ready
        loop = self._vloop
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
        super().__init__(selector=_VirtualSelector(self))

    def time(self) -> float:
        return self._now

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
