"""The ``swarm-agent`` command: one module per verb.

More in docs/modules.md."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: Verb modules, imported lazily so that ``swarm-agent distances`` does not pay for
#: MAVSDK or matplotlib.
VERBS: dict[str, str] = {
    "run": "swarm_agent.cli.run",
    "sim": "swarm_agent.cli.sim",
    "sweep": "swarm_agent.cli.sweep",
    "report": "swarm_agent.cli.report",
    "sitl": "swarm_agent.cli.sitl",
    "autopilot-sim": "swarm_agent.cli.autopilot_sim",
    "base": "swarm_agent.cli.base",
    "fleet": "swarm_agent.cli.fleet",
    "distances": "swarm_agent.cli.distances",
    "keygen": "swarm_agent.cli.keygen",
    "demo": "swarm_agent.cli.demo",
}


class UsageError(Exception):
    """Bad input detected by a verb: printed, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="swarm-agent", description="Decentralised UAV collision avoidance and flocking."
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    # Import only the verb asked for (and all of them for --help).
    wanted = [a for a in argv if a in VERBS][:1] or list(VERBS)
    for verb in VERBS:
        if verb not in wanted:
            sub.add_parser(verb, help=f"(see swarm-agent {verb} --help)")
            continue
        try:
            module = importlib.import_module(VERBS[verb])
        except ModuleNotFoundError as exc:
            if exc.name != VERBS[verb]:
                raise
            sub.add_parser(verb, help="(not available in this build)")
            continue
        module.register(sub)
    return parser


def _version() -> str:
    from swarm_agent import __version__

    return f"swarm-agent {__version__}"


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list)
    args = parser.parse_args(args_list)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    from swarm_agent.config.errors import ConfigError

    try:
        return int(func(args))
    except (UsageError, ConfigError) as exc:
        print(f"swarm-agent {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
