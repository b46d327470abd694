"""One UAV of a run (``UavSlot``): its processes, its files and what they recorded."""

from __future__ import annotations

import signal
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from swarm_agent.config.scenario import UavSpec
from swarm_agent.core.params import BehaviourParams
from swarm_agent.sitl.harness.logs import AgentTrack, JsonlTail, TruthTrack
from swarm_agent.sitl.harness.processes import Child


@dataclass
class UavSlot:
    """One UAV of the run: its processes, files and what they recorded."""

    spec: UavSpec
    params: BehaviourParams
    index: int
    sysid: int
    vehicle_url: str
    profile: Path
    agent_log: Path
    truth_log: Path
    autopilot: Child | None = None
    agent: Child | None = None
    agent_track: AgentTrack = field(default_factory=AgentTrack)
    truth: TruthTrack = field(default_factory=TruthTrack)
    agent_tail: JsonlTail | None = None
    truth_tail: JsonlTail | None = None

    @property
    def id(self) -> int:
        return int(self.spec.id)


def kill_all_of(slots: Iterable[UavSlot]) -> None:
    """SIGKILL the processes of ``slots`` still running (synchronous)."""
    for s in slots:
        for child in (s.agent, s.autopilot):
            if child is not None:
                child.send_signal(signal.SIGKILL)
