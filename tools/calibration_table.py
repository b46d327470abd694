"""Print the README's calibration table: a lone UAV flown by the full agent in the
simulator on the chapter-5 legs (see ``swarm_agent/experiments/calibration.py``).

    .venv/bin/python tools/calibration_table.py [--seed N]
"""

from __future__ import annotations

import argparse

from swarm_agent.experiments.calibration import fly_all, markdown_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    args = ap.parse_args()
    print(markdown_table(fly_all(args.seed)))


if __name__ == "__main__":
    main()
