"""Old path of ``swarm_agent.analysis.outputs``, kept only for ``sitl/harness.py`` until it
imports the new one (delete then)."""

from swarm_agent.analysis.outputs import *  # noqa: F403
