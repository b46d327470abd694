"""Old path of ``swarm_agent.analysis.metrics``, kept only for ``sitl/harness.py`` until it
imports the new one (delete then)."""

from swarm_agent.analysis.metrics import *  # noqa: F403
