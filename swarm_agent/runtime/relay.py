"""The command relay: an agent re-broadcasts each relayable SERVICE frame it accepted,
once, so that a command reaches every UAV connected to the base station through neighbours.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import random
from collections.abc import Callable

from swarm_agent.core import messages as msg
from swarm_agent.radios.base import Radio, RadioError

#: Upper end of the random relay delay, s (a 31–33-byte XBee frame takes ≈ 2 ms on air).
RELAY_MAX_DELAY_S = 0.05


class CommandRelay:
    """Schedules the relay copies of one agent; ``relayed`` counts the copies sent."""

    def __init__(
        self,
        radio: Radio,
        rng: random.Random,
        *,
        max_delay_s: float = RELAY_MAX_DELAY_S,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        if not max_delay_s >= 0:
            raise ValueError(f"max_delay_s must be >= 0, got {max_delay_s}")
        self.radio = radio
        self.rng = rng
        self.max_delay_s = max_delay_s
        self.on_error = on_error
        self.relayed = 0
        """Copies sent."""
        self.failed = 0
        """Copies the radio refused."""
        self._pending: set[asyncio.TimerHandle] = set()
        self._sending: set[asyncio.Task[None]] = set()

    def offer(self, frame: bytes, service: msg.Service) -> bool:
        """An accepted SERVICE frame: schedule its relay copy if it is to be relayed."""
        copy = msg.relay_copy(frame, service)
        if copy is None:
            return False
        loop = asyncio.get_running_loop()
        delay = self.rng.uniform(0.0, self.max_delay_s)

        def fire() -> None:
            self._pending.discard(handle)
            task = loop.create_task(self._send(copy), name="relay")
            self._sending.add(task)
            task.add_done_callback(self._sending.discard)

        handle = loop.call_later(delay, fire)
        self._pending.add(handle)
        return True

    async def _send(self, frame: bytes) -> None:
        try:
            await self.radio.send(frame)
        except RadioError as exc:
            self.failed += 1
            if self.on_error is not None:
                self.on_error(str(exc))
            return
        self.relayed += 1

    def cancel(self) -> None:
        """Drop the copies not sent yet (the radio is closing)."""
        for h in self._pending:
            h.cancel()
        self._pending.clear()
        for t in self._sending:
            t.cancel()
