"""Old path of ``swarm_agent.analysis.trajectory``, kept only for ``sitl/harness.py`` until it
imports the new one (delete then)."""

from swarm_agent.analysis.trajectory import *  # noqa: F403
