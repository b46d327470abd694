"""Reading what the processes record while they run: the new lines of a JSON-lines file,
an agent's log (``AgentTrack``) and an autopilot's ground truth (``TruthTrack``)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class JsonlTail:
    """Reads the complete new lines of a growing JSON-lines file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._pos = 0
        self._partial = b""

    def read(self) -> list[dict[str, Any]]:
        try:
            with self.path.open("rb") as fh:
                fh.seek(self._pos)
                data = fh.read()
        except FileNotFoundError:
            return []
        self._pos += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        out = []
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                continue  # a line torn by a killed process
            if isinstance(record, dict):
                out.append(record)
        return out


@dataclass
class AgentTrack:
    """What one agent's JSON log said."""

    transitions: list[tuple[float, str]] = field(default_factory=list)
    """(loop time, new state) of every state change, ALARM included."""
    state: str = "IDLE"
    """Latest state seen in any record."""
    alarm_reason: str | None = None
    reached_goals: int = 0
    mission_time_s: float | None = None
    """Mission time when the last goal was reached."""
    stop: dict[str, Any] | None = None
    """The ``agent_stop`` record, once written."""
    errors: list[str] = field(default_factory=list)

    def feed(self, record: Mapping[str, Any], n_goals: int) -> None:
        if isinstance(record.get("state"), str):
            self.state = record["state"]
        event = record.get("event")
        if event in ("state", "alarm") and isinstance(record.get("new"), str):
            self.transitions.append((float(record.get("t", math.nan)), record["new"]))
            self.state = record["new"]
            goal_index = record.get("goal_index")
            if isinstance(goal_index, int):
                self.reached_goals = max(self.reached_goals, goal_index)
            if record["new"] == "AT_GOAL" and self.reached_goals >= n_goals:
                mt = record.get("mission_time_s")
                self.mission_time_s = float(mt) if isinstance(mt, int | float) else None
            if event == "alarm":
                self.alarm_reason = str(record.get("reason") or "alarm")
        elif event == "agent_stop":
            self.stop = dict(record)
            if isinstance(record.get("final_state"), str):
                self.state = record["final_state"]
            if record.get("alarm_reason") and self.alarm_reason is None:
                self.alarm_reason = str(record["alarm_reason"])
        elif event == "error":
            self.errors.append(f"{record.get('task')}: {record.get('error')}")


@dataclass
class TruthTrack:
    """What one autopilot's truth log said."""

    t: list[float] = field(default_factory=list)
    values: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    """north, east, down, vn, ve per state record."""
    modes: list[str] = field(default_factory=list)
    setpoint_t: list[float] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    """(loop time, event, mode) of mode changes and failsafes."""
    texts: list[tuple[float, str, str]] = field(default_factory=list)
    """(loop time, severity, text) of the autopilot's STATUSTEXTs (PX4 runs)."""

    def feed(self, record: Mapping[str, Any]) -> None:
        kind = record.get("kind")
        t = record.get("t_s")
        if not isinstance(t, int | float):
            return
        if kind == "state":
            try:
                vals = tuple(
                    float(record[k]) for k in ("north_m", "east_m", "down_m", "vn_mps", "ve_mps")
                )
            except (KeyError, TypeError, ValueError):
                return
            if self.t and t <= self.t[-1]:
                return
            self.t.append(float(t))
            self.values.append(vals)  # type: ignore[arg-type]
            self.modes.append(str(record.get("mode", "UNKNOWN")))
        elif kind == "setpoint":
            self.setpoint_t.append(float(t))
        elif kind == "event":
            self.events.append((float(t), str(record.get("event")), str(record.get("mode"))))
        elif kind == "statustext":
            self.texts.append((float(t), str(record.get("severity")), str(record.get("text"))))

    @property
    def latest(self) -> tuple[float, float, float, float, float] | None:
        return self.values[-1] if self.values else None
