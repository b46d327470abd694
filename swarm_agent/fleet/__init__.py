"""The fleet launcher: deploy, start, watch, stop and collect agents on UAVs over ssh.

``config`` reads fleet files, ``remote`` builds the shell scripts run on the hosts
(and parses their output), ``ops`` runs the operations concurrently with asyncssh,
``toml_out`` writes the deployed profiles. ``swarm-agent fleet`` is the command.
"""

from swarm_agent.fleet.config import Fleet, Host, load_fleet

__all__ = ["Fleet", "Host", "load_fleet"]
