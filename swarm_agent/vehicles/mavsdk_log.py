"""MAVSDK's own log routed to stderr, below a chosen level dropped."""

from __future__ import annotations

import sys
from typing import Any


def quiet_mavsdk(level_name: str) -> None:
    """Route MAVSDK's log to stderr, dropping records below ``level_name``."""
    from mavsdk import LogLevel, log_subscribe

    lowest = LogLevel[level_name.upper()]

    def handler(level: Any, message: str, file: str | None, line: int) -> bool:
        if level >= lowest:
            print(f"mavsdk {level.name.lower()}: {message}", file=sys.stderr)
        return True

    log_subscribe(handler)
