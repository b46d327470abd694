"""A run's child processes: each in its own session, dying with the harness, reaped by
``wait4`` (for its CPU time) and stopped with SIGTERM, then SIGKILL."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

_children: weakref.WeakSet[Child] = weakref.WeakSet()
"""Every child still known, for the last-resort ``kill_all``."""


def _pdeathsig() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking Linux to SIGTERM the child when we die (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None

    def preexec() -> None:
        prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG

    return preexec


_PREEXEC = _pdeathsig()


class Child:
    """One child process: started at once, reaped by ``wait4`` in a thread so its own CPU
    time is known exactly, stopped with SIGTERM then SIGKILL."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        output: Path,
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self._loop = asyncio.get_running_loop()
        self.started_s = self._loop.time()
        self.exit_s: float | None = None
        self.cpu_s: float | None = None
        """User + system CPU seconds of the process, once it has exited."""
        self._exited: asyncio.Future[int] = self._loop.create_future()
        self._lock = threading.Lock()
        self._returncode: int | None = None
        output.parent.mkdir(parents=True, exist_ok=True)
        with output.open("wb") as fh:
            self._proc = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=dict(env) if env is not None else None,
                cwd=cwd,
                start_new_session=True,
                preexec_fn=_PREEXEC,
            )
        self.pid = self._proc.pid
        self.output = output
        _children.add(self)
        threading.Thread(target=self._reap, name=f"reap-{name}", daemon=True).start()

    def _reap(self) -> None:
        cpu: float | None = None
        while True:
            try:
                _, status, usage = os.wait4(self.pid, 0)
                code = os.waitstatus_to_exitcode(status)
                cpu = usage.ru_utime + usage.ru_stime
                break
            except InterruptedError:
                continue
            except ChildProcessError:  # reaped elsewhere: exit status unknown
                code = -1
                break
        with self._lock:
            self._returncode = code
            self._proc.returncode = code  # Popen must never wait for it or signal it again
        with contextlib.suppress(RuntimeError):  # the loop may be gone (interpreter exit)
            self._loop.call_soon_threadsafe(self._done, code, cpu)

    def _done(self, code: int, cpu: float | None) -> None:
        self.exit_s = self._loop.time()
        self.cpu_s = cpu
        if not self._exited.done():
            self._exited.set_result(code)

    def last_output(self, max_chars: int = 300) -> str:
        """The last non-empty line the process printed."""
        try:
            with self.output.open("rb") as fh:
                fh.seek(0, os.SEEK_END)
                fh.seek(max(0, fh.tell() - 4096))
                tail = fh.read().decode("utf-8", errors="replace")
        except OSError:
            return ""
        lines = [ln.strip() for ln in tail.splitlines() if ln.strip()]
        return lines[-1][:max_chars] if lines else ""

    @property
    def returncode(self) -> int | None:
        with self._lock:
            return self._returncode

    @property
    def running(self) -> bool:
        return self.returncode is None

    def send_signal(self, sig: int) -> bool:
        """Signal the process if it still runs; True if sent."""
        with self._lock:
            if self._returncode is not None:
                return False
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                return False
            return True

    async def wait(self, timeout_s: float | None = None) -> int | None:
        """The exit code, or None if still running after ``timeout_s``."""
        try:
            return await asyncio.wait_for(asyncio.shield(self._exited), timeout_s)
        except TimeoutError:
            return None

    async def stop(self, grace_s: float) -> int | None:
        """SIGTERM, wait ``grace_s``, SIGKILL; the exit code."""
        if self.running:
            self.send_signal(signal.SIGTERM)
            code = await self.wait(grace_s)
            if code is not None:
                return code
            self.send_signal(signal.SIGKILL)
        return await self.wait(5.0)


def kill_all() -> None:
    """SIGKILL every child still running (last resort, synchronous)."""
    for child in list(_children):
        child.send_signal(signal.SIGKILL)
