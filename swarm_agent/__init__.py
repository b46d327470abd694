"""swarm-agent: decentralised collision avoidance and flocking for UAV swarms.

Layout (each sub-package says what it may import):

- ``core``      pure algorithms and protocol state: planner, distances, neighbour
                table, message codec, mission state machine. No I/O, no clocks.
- ``vehicles``  flight-controller adapters behind one interface (``sim://``, MAVSDK).
- ``radios``    radio adapters behind one interface (``mem://``, UDP, XBee).
- ``runtime``   the agent: one asyncio event loop wiring core, vehicle and radio.
- ``sim``       the built-in simulator: world models, virtual time, metrics, figures.
- ``sitl``      the MAVLink path: simulated autopilot process and SITL harness.
- ``fleet``     field deployment over ssh.
- ``cli``       the ``swarm-agent`` command.
"""

__version__ = "0.1.0"
