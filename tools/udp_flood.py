"""A bounded UDP junk flooder for tests of a hostile network, on loopback only.

    python tools/udp_flood.py --port 47000 --seconds 3 [--count N] [--rate R]
        [--size 66] [--kind random|header] [--key-id 1]

Sends datagrams to ``127.255.255.255:PORT`` (the loopback broadcast every agent on the
machine hears) until ``--seconds`` have passed or ``--count`` have been sent, at most
``--rate`` per second (0: as fast as it can), then prints one JSON line:
``{"sent": N, "seconds": S, "rate_per_s": R, "errors": E}``.

``--kind random``: random bytes (anyone on the Wi-Fi network can do it; the kernel
filter drops them). ``--kind header``: random bytes behind a valid-looking header
(magic, version, FLOCAM type, the fleet's key id), so every frame reaches the
verifier and costs it an HMAC — the worst an attacker without the key can do.

Refuses any destination but loopback: it is a test tool, not a weapon.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time

LOOPBACK_BROADCAST = "127.255.255.255"
MAX_SECONDS = 60.0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--addr", default=LOOPBACK_BROADCAST)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--count", type=int, default=0, help="stop after this many (0: no limit)")
    p.add_argument("--rate", type=float, default=0.0, help="datagrams per second (0: flat out)")
    p.add_argument("--size", type=int, default=66)
    p.add_argument("--kind", choices=["random", "header"], default="random")
    p.add_argument("--key-id", type=int, default=1)
    args = p.parse_args(argv)
    if not args.addr.startswith("127."):
        p.error(f"--addr must be a loopback address (127.x.x.x), got {args.addr}")
    if not 0 < args.seconds <= MAX_SECONDS:
        p.error(f"--seconds must be in (0, {MAX_SECONDS:g}]")
    if not 1 <= args.port <= 65535 or not 1 <= args.size <= 1472:
        p.error("--port must be 1..65535 and --size 1..1472")
    if args.count < 0 or args.rate < 0:
        p.error("--count and --rate must be >= 0")

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    sock.connect((args.addr, args.port))
    # A pool of distinct datagrams, so receivers cannot learn one and skip it.
    pool = []
    for _ in range(256):
        body = bytearray(os.urandom(args.size))
        if args.kind == "header" and args.size >= 4:
            body[0:4] = bytes((0xA7, 1, 1, args.key_id & 0xFF))
        pool.append(bytes(body))
    sent = errors = 0
    t0 = time.monotonic()
    deadline = t0 + args.seconds
    gap = 1.0 / args.rate if args.rate > 0 else 0.0
    next_t = t0
    while True:
        now = time.monotonic()
        if now >= deadline or (args.count and sent >= args.count):
            break
        if gap:
            if now < next_t:
                time.sleep(min(next_t - now, 0.01))
                continue
            next_t += gap
        for _ in range(1 if gap else 64):
            try:
                sock.send(pool[sent & 0xFF])
                sent += 1
            except OSError:  # ENOBUFS and friends: the kernel is full, keep going
                errors += 1
            if args.count and sent >= args.count:
                break
    elapsed = time.monotonic() - t0
    print(
        json.dumps(
            {
                "sent": sent,
                "seconds": round(elapsed, 3),
                "rate_per_s": round(sent / elapsed, 1) if elapsed else 0.0,
                "errors": errors,
            }
        ),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
