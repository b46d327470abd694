import sys

from swarm_agent.cli import main

sys.exit(main())
