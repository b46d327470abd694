"""The base station: broadcast an authenticated START/STOP/LAND and watch how the
UAVs' FLOCAM mission states respond."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from swarm_agent.core import messages as msg
from swarm_agent.core.mission import MissionState
from swarm_agent.radios.base import Radio

#: Sender id the base station uses (UAV ids start at 1).
BASE_STATION_ID = 0
#: How many times agents may relay a command (the signed hop limit; 0: not relayed).
DEFAULT_HOP_LIMIT = 8


@dataclass
class CommandReport:
    """States seen before and after the command, per UAV id."""

    command: str
    before: dict[int, str] = field(default_factory=dict)
    after: dict[int, str] = field(default_factory=dict)
    frames_sent: int = 0

    @property
    def changed(self) -> dict[int, tuple[str, str]]:
        return {
            uid: (self.before.get(uid, "?"), st)
            for uid, st in self.after.items()
            if self.before.get(uid) != st
        }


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
        self._message_id = int(wall() * 10) & 0xFFFFFFFF
        self._last_ts: float | None = None

    async def _listen(self) -> None:
        async for frame in self.radio.frames():
            m = self.verifier.accept(frame, self.wall())
            if isinstance(m, msg.Flocam):
                try:
                    self.states[m.sender_id] = MissionState(m.mission_state).name
                except ValueError:
                    self.states[m.sender_id] = str(m.mission_state)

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
        repeat: int = 3,
        interval_s: float = 0.3,
        listen_before_s: float = 1.5,
        listen_after_s: float = 2.5,
    ) -> CommandReport:
        """Listen, send ``command`` ``repeat`` times (lossy links), listen again."""
        report = CommandReport(command.name)
        listener = asyncio.create_task(self._listen(), name="base-listen")
        try:
            await asyncio.sleep(listen_before_s)
            report.before = dict(self.states)
            for i in range(repeat):
                await self.radio.send(self.service_frame(command, target_id))
                report.frames_sent += 1
                if i + 1 < repeat:
                    await asyncio.sleep(interval_s)
            await asyncio.sleep(listen_after_s)
            report.after = dict(self.states)
        finally:
            listener.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await listener
        return report
