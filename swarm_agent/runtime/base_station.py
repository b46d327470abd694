"""The base station: broadcast an authenticated START/STOP/LAND and watch the UAVs'
broadcast mission states until every expected UAV has confirmed it.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionState
from swarm_agent.radios.base import Radio

BASE_STATION_ID = msg.BASE_STATION_ID
"""Sender id the base station uses (``core.messages``)."""
#: How many times agents may relay a command (the signed hop limit; 0: not relayed).
DEFAULT_HOP_LIMIT = 8

#: The broadcast states that show a UAV has acted on a command.
CONFIRMING: dict[msg.Command, frozenset[str]] = {
    msg.Command.START: frozenset({"FLYING", "AT_GOAL"}),
    msg.Command.STOP: frozenset({"AT_START", "AT_GOAL", "LANDING", "DONE"}),
    msg.Command.LAND: frozenset({"LANDING", "DONE"}),
}


@dataclass
class CommandReport:
    """What the UAVs' broadcast states said before and after a command."""

    command: str
    before: dict[int, str] = field(default_factory=dict)
    """State per UAV heard before the first send."""
    after: dict[int, str] = field(default_factory=dict)
    """Newest state per UAV heard after the first send (only those heard since)."""
    confirmed: dict[int, float] = field(default_factory=dict)
    """UAV → seconds from the first send to its first confirming state."""
    expected: set[int] = field(default_factory=set)
    frames_sent: int = 0
    elapsed_s: float = 0.0

    @property
    def changed(self) -> dict[int, tuple[str, str]]:
        """UAVs heard before and after whose state differs: (before, after)."""
        return {
            uid: (self.before[uid], st)
            for uid, st in self.after.items()
            if uid in self.before and self.before[uid] != st
        }

    @property
    def missing(self) -> list[int]:
        """Expected UAVs that did not confirm."""
        return sorted(self.expected - self.confirmed.keys())

    @property
    def ok(self) -> bool:
        """Every expected UAV confirmed (and at least one was expected)."""
        return bool(self.expected) and not self.missing

    def describe(self, uav_id: int) -> str:
        """One honest line: what was seen of ``uav_id`` and whether it confirmed."""
        before = self.before.get(uav_id)
        after = self.after.get(uav_id)
        if before is None and after is None:
            return f"uav {uav_id}: not heard (NOT confirmed)"
        if after is None:
            return f"uav {uav_id}: {before}, not heard since the command (NOT confirmed)"
        if uav_id in self.confirmed:
            verdict = f"confirmed after {self.confirmed[uav_id]:.1f} s"
        else:
            verdict = "NOT confirmed"
        if before is None:
            return f"uav {uav_id}: not heard before, now {after} ({verdict})"
        if before == after:
            return f"uav {uav_id}: {after} (unchanged; {verdict})"
        return f"uav {uav_id}: {before} -> {after} (changed; {verdict})"


class BaseStation:
    """Sends service commands and listens to FLOCAM states."""

    def __init__(
        self,
        radio: Radio,
        keyring: msg.Keyring,
        *,
        wall: Callable[[], float] = time.time,
        hop_limit: int = DEFAULT_HOP_LIMIT,
    ):
        if not (isinstance(hop_limit, int) and 0 <= hop_limit <= 255):
            raise ValueError(f"hop_limit must be an integer 0…255, got {hop_limit!r}")
        self.hop_limit = hop_limit
        self.radio = radio
        self.keyring = keyring
        self.wall = wall
        self.verifier = msg.FrameVerifier(keyring)
        self.states: dict[int, str] = {}
        """Newest broadcast mission state per UAV."""
        self.heard_at: dict[int, float] = {}
        """Loop time each UAV's newest *confirming-relevant* state was first seen since
        ``heard_at`` was last cleared (the first send of a command)."""
        self._message_id = int(wall() * 10) & 0xFFFFFFFF
        self._last_ts: float | None = None

    async def _listen(self) -> None:
        async for frame in self.radio.frames():
            m = self.verifier.accept(frame, self.wall())
            if isinstance(m, msg.Flocam):
                try:
                    state = MissionState(m.mission_state).name
                except ValueError:
                    state = str(m.mission_state)
                if self.states.get(m.sender_id) != state or m.sender_id not in self.heard_at:
                    self.heard_at[m.sender_id] = asyncio.get_running_loop().time()
                self.states[m.sender_id] = state

    def service_frame(self, command: msg.Command, target_id: int = 0) -> bytes:
        self._message_id = (self._message_id + 1) & 0xFFFFFFFF
        self._last_ts = msg.next_timestamp(self._last_ts, self.wall())
        return msg.encode(
            msg.Service(
                sender_id=BASE_STATION_ID,
                message_id=self._message_id,
                timestamp_s=self._last_ts,
                command=command,
                target_id=target_id,
                hop_limit=self.hop_limit,
            ),
            self.keyring,
        )

    async def command(
        self,
        command: msg.Command,
        *,
        target_id: int = 0,
        expect: Iterable[int] = (),
        repeat: int = 3,
        interval_s: float = 0.5,
        timeout_s: float = 10.0,
        listen_before_s: float = 1.5,
        listen_after_s: float = 2.5,
    ) -> CommandReport:
        """Listen, then send ``command`` until every expected UAV confirms it or
        ``timeout_s`` passes (at least ``repeat`` times, ``interval_s`` apart).

        Expected: ``target_id`` alone when given; else the UAVs in ``expect`` plus every
        UAV heard (before or meanwhile). With nobody expected (none named, none heard)
        it sends ``repeat`` times and listens ``listen_after_s`` for anyone to answer.
        """
        loop = asyncio.get_running_loop()
        report = CommandReport(command.name)
        confirming = CONFIRMING[command]
        named = {target_id} if target_id else set(expect)
        listener = asyncio.create_task(self._listen(), name="base-listen")
        try:
            await asyncio.sleep(listen_before_s)
            report.before = dict(self.states)
            self.heard_at.clear()
            t0 = loop.time()
            deadline = t0 + timeout_s
            next_send = t0

            def settle() -> None:
                # Newest states heard since the first send; confirmations.
                for uid, state in self.states.items():
                    if uid not in self.heard_at:
                        continue
                    if target_id and uid != target_id:
                        continue
                    report.after[uid] = state
                    if state in confirming and uid not in report.confirmed:
                        report.confirmed[uid] = round(self.heard_at[uid] - t0, 3)
                report.expected = set(named)
                if not target_id:
                    report.expected |= set(report.before) | set(report.after)

            while True:
                now = loop.time()
                if now >= next_send:
                    await self.radio.send(self.service_frame(command, target_id))
                    report.frames_sent += 1
                    next_send = now + interval_s
                await asyncio.sleep(min(0.05, interval_s))
                settle()
                enough = report.frames_sent >= repeat
                if report.expected and not report.missing and enough:
                    break
                if not report.expected and enough:
                    # Nobody to wait for: listen a while for anyone to answer.
                    await asyncio.sleep(listen_after_s)
                    settle()
                    break
                if loop.time() >= deadline and enough:
                    break
            report.elapsed_s = round(loop.time() - t0, 3)
        finally:
            listener.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await listener
        return report
