"""swarm-agent: decentralised collision avoidance and flocking for UAV swarms.

More in docs/modules.md."""

__version__ = "0.1.0"
