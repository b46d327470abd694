"""The fleet launcher: deploy, start, watch, stop and collect agents on UAVs over ssh.

More in docs/modules.md."""

from swarm_agent.fleet.config import Fleet, Host, load_fleet

__all__ = ["Fleet", "Host", "load_fleet"]
