"""Optional coverage-guided fuzzing with atheris (not a dependency of the project).

Targets: ``frame`` (``FrameVerifier.accept`` on arbitrary bytes; also re-signs the
input with the fleet key so the decoder behind the tag is explored), ``scenario``
(``load_scenario_text``) and ``fault`` (``parse_fault_option``). Anything but a
rejection is a finding. Run, e.g. for a minute::

    .venv/bin/pip install atheris
    .venv/bin/python bench/fuzz_atheris.py frame -max_total_time=60
"""

from __future__ import annotations

import hashlib
import hmac
import sys

import atheris  # type: ignore[import-not-found]

with atheris.instrument_imports():
    from swarm_agent.config import ConfigError, load_scenario_text
    from swarm_agent.core import messages as msg
    from swarm_agent.experiments.faults import parse_fault_option

KEY = bytes(range(32))
VERIFIER = msg.FrameVerifier(msg.Keyring({1: KEY}))
NOW = 1.8e9


def frame(data: bytes) -> None:
    VERIFIER.accept(data, NOW)
    if len(data) > msg.TAG_BYTES:
        body = data[: -msg.TAG_BYTES]
        VERIFIER.accept(body + hmac.new(KEY, body, hashlib.sha256).digest()[:12], NOW)


def scenario(data: bytes) -> None:
    text = atheris.FuzzedDataProvider(data).ConsumeUnicodeNoSurrogates(4096)
    try:
        load_scenario_text(text, "fuzz.toml")
    except ConfigError:
        pass


def fault(data: bytes) -> None:
    text = atheris.FuzzedDataProvider(data).ConsumeUnicodeNoSurrogates(256)
    try:
        parse_fault_option(text)
    except ValueError:
        pass


TARGETS = {"frame": frame, "scenario": scenario, "fault": fault}


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        raise SystemExit(f"usage: fuzz_atheris.py {{{','.join(TARGETS)}}} [libFuzzer options]")
    target = TARGETS[sys.argv.pop(1)]
    atheris.Setup(sys.argv, target)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
