"""``swarm-agent sim --realtime --web HOST:PORT``: the live page of a simulated flight,
fed by what the simulated base station's radio hears (as ``base watch`` would at the
origin)."""

from __future__ import annotations

import socket
import sys
from collections.abc import Callable

from swarm_agent.config.scenario import Scenario
from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.experiments.runner import Observer
from swarm_agent.radios.base import Radio
from swarm_agent.watch.listen import listen
from swarm_agent.watch.view import SwarmView
from swarm_agent.watch.web import LivePage, bound_url, parse_host_port


def _check_bind(host: str, port: int) -> None:
    """Fail before the flight starts when ``host:port`` cannot be listened on."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        with socket.socket(infos[0][0], socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(infos[0][4])
    except OSError as exc:
        raise ValueError(f"--web {host}:{port}: cannot listen: {exc.strerror or exc}") from None


def web_observer(address: str, scenario: Scenario) -> Observer:
    """The observer coroutine for ``simulate``; ValueError on a bad or busy address."""
    host, port = parse_host_port(address)
    _check_bind(host, port)
    params = scenario.params_for(scenario.uavs[0])

    async def observe(
        radio: Radio, keyring: msg.Keyring, wall: Callable[[], float], origin: Origin
    ) -> None:
        view = SwarmView(
            origin,
            safety_distance_m=params.safety_distance_m,
            min_flock_distance_m=params.min_flock_distance_m,
            comm_period_s=params.comm_period_s,
            origin_source=f"scenario {scenario.name}",
        )
        page = LivePage(lambda: view.snapshot(wall(), trails=True).to_json())
        try:
            async with page.serving(host, port) as server:
                print(f"live page: {bound_url(server)}", flush=True)
                await listen(radio, keyring, view, wall=wall)
        except (OSError, ValueError) as exc:
            # The page is a spectator: the flight goes on without it.
            print(f"live page stopped: {exc}", file=sys.stderr, flush=True)

    return observe
