"""The terminal view's text: every UAV's line, the closest pair and the pairs under
their limit on top, and big swarms cut to the terminal's height, alerts first."""

from __future__ import annotations

import io

from rich.console import Console
from test_view import ORIGIN, T0, flocam

from swarm_agent.core.mission import MissionState
from swarm_agent.watch.terminal import render
from swarm_agent.watch.view import SwarmView


def text(view: SwarmView, height: int | None = None) -> str:
    c = Console(file=io.StringIO(), width=140, color_system=None)
    c.print(render(view.snapshot(T0 + 1), height=height))
    out = c.file.getvalue()  # type: ignore[attr-defined]
    assert isinstance(out, str)
    return out


def uav_lines(screen: str) -> dict[int, str]:
    out = {}
    for line in screen.splitlines():
        first = line.split()[0] if line.split() else ""
        if first.isdigit():
            out[int(first)] = line
    return out


def test_every_uav_has_a_line_and_the_close_pair_is_on_top() -> None:
    v = SwarmView(ORIGIN, safety_distance_m=5.0)
    v.hear(flocam(1, 0.0, 0.0, vel=(2.0, 0.0, 0.0)), T0)
    v.hear(flocam(2, 3.0, 0.0), T0)
    v.hear(flocam(3, 40.0, 0.0, state=MissionState.AT_START), T0)
    screen = text(v)
    lines = uav_lines(screen)
    assert sorted(lines) == [1, 2, 3]
    assert "FLYING" in lines[1] and "AT_START" in lines[3] and "too close" in lines[1]
    assert lines[1].split()[3:5] == ["0.0", "0.0"] and lines[1].split()[6] == "2.0"
    head = screen.splitlines()
    assert head[1].startswith("closest pair: uav 1 – uav 2  3.0 m (limit 5 m)")
    assert head[2].startswith("UNDER THE LIMIT: uav 1 – uav 2  3.0 m < 5 m")


def test_a_big_swarm_is_cut_to_the_terminal_alerts_first() -> None:
    v = SwarmView(ORIGIN)
    for u in range(1, 101):
        state = MissionState.ALARM if u == 77 else MissionState.FLYING
        v.hear(flocam(u, 20.0 * u, 0.0, state=state), T0)
    screen = text(v, height=30)
    lines = uav_lines(screen)
    assert len(screen.splitlines()) <= 30
    assert 77 in lines and "ALARM" in lines[77]
    assert len(lines) >= 20
    assert f"… and {100 - len(lines)} more UAV(s) without alerts" in screen
    assert len(uav_lines(text(v))) == 100
