"""``swarm-agent keygen OUT [--key-id N] [--add] [--force]``: create a fleet key file
(mode 0600) with a fresh random key, or add a key to one for rotation.

Rotation: ``--add`` a key, give the file to every UAV and the base station (every key in
it is accepted), and edit the old key out later. More in docs/modules.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_agent.cli import UsageError
from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import KeyFileError, load_keyring, new_key, write_keyfile


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "keygen",
        help="create a fleet key file, or add a key for rotation",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("out", metavar="OUT", type=Path, help="key file to create (mode 0600)")
    p.add_argument(
        "--key-id",
        type=int,
        default=None,
        metavar="N",
        help="id of the new key, 0–255 (default: 1, or one above the highest with --add)",
    )
    p.add_argument(
        "--add",
        action="store_true",
        help="add a new key to the existing file OUT and make it the send key",
    )
    p.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    key_id: int | None = args.key_id
    if key_id is not None and not 0 <= key_id <= 255:
        raise UsageError(f"--key-id must be 0–255, got {key_id}")
    if args.add:
        try:
            ring = load_keyring(out)
        except KeyFileError as exc:
            raise UsageError(str(exc)) from None
        if key_id is None:
            key_id = max(ring) + 1
            if key_id > 255:
                raise UsageError(f"{out} already uses key id 255; pass a free --key-id")
        elif key_id in ring.keys:
            raise UsageError(f"key id {key_id} already exists in {out}; pick another --key-id")
        ring = ring.with_key(key_id, new_key(), send=True)
        overwrite = True
    else:
        if out.exists() and not args.force:
            raise UsageError(f"{out} already exists; use --force to overwrite or --add to rotate")
        ring = Keyring({1 if key_id is None else key_id: new_key()})
        overwrite = args.force
    try:
        write_keyfile(out, ring, overwrite=overwrite)
    except KeyFileError as exc:
        raise UsageError(str(exc)) from None
    ids = ", ".join(str(k) for k in ring)
    print(f"wrote {out}: send key {ring.send_key_id}, keys {ids} (mode 0600)")
    return 0
