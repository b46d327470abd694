"""Fixtures of the fleet tests: real sshd servers (see sshlab.py)."""

from sshlab import loopback_sshd, netns_lab

__all__ = ["loopback_sshd", "netns_lab"]
