"""Fuzzing the two doors bad input comes through: radio frames and configuration text.

1. ``FRAMES`` generated frames through one ``core.messages.FrameVerifier``: random
   bytes of random length, valid frames with random bit flips / byte changes /
   truncations / extensions / splices, valid frames whose payload was randomised and
   then re-signed with the fleet key (so the value checks behind the tag are reached
   too), and plain valid frames. Nothing may escape ``accept`` but a message or a
   ``Rejected``; a mutated frame may only be accepted if it was re-signed.
2. ``TEXTS`` mutated scenario and profile files (the shipped ones: lines dropped,
   doubled, swapped, values replaced by odd ones, characters flipped, text cut)
   through ``load_scenario_text`` / ``load_profile_text``, and mutated fault options
   through ``parse_fault_option``: only ``ConfigError`` / ``ValueError`` may come out.

Prints the counts per outcome and rejection reason and the time taken; exits non-zero
if anything escaped. Run: ``.venv/bin/python bench/bench_fuzz.py [FRAMES [TEXTS]]``.
"""

from __future__ import annotations

import hashlib
import hmac
import random
import sys
import time
import traceback
from collections import Counter
from pathlib import Path

from swarm_agent.config import ConfigError, load_profile_text, load_scenario_text
from swarm_agent.core import messages as msg
from swarm_agent.experiments.faults import parse_fault_option

ROOT = Path(__file__).resolve().parents[1]
FRAMES = 1_000_000
TEXTS = 10_000
KEY = bytes(range(32))
KEYRING = msg.Keyring({1: KEY})
NOW = 1.8e9
ODD_VALUES = [
    "-1",
    "0",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    '""',
    '"x"',
    "true",
    "[]",
    "[1]",
    "[[1, 2], 3]",
    "{}",
    "{ a = 1 }",
    "2147483648",
    "-9223372036854775808",
    "1979-05-27T07:32:00Z",
    "0.0000001",
    '"sim://?start=a,b"',
    '"udp-broadcast://:99999"',
    '"xbee:///dev/null?baud=-1"',
]


def _valid_frames(rng: random.Random, n: int) -> list[bytes]:
    out = []
    for k in range(n):
        if k % 4 == 0:
            m: msg.Message = msg.Service(
                rng.randrange(0, 65536),
                rng.randrange(1, 1 << 32),
                NOW + rng.uniform(-30, 30),
                rng.choice(list(msg.Command)),
                rng.randrange(0, 5),
            )
        else:
            m = msg.Flocam(
                sender_id=rng.randrange(0, 65536),
                message_id=rng.randrange(1, 1 << 32),
                timestamp_s=NOW + rng.uniform(-30, 30),
                lat_deg=rng.uniform(-90, 90),
                lon_deg=rng.uniform(-180, 180),
                alt_amsl_m=rng.uniform(-500, 9000),
                velocity_ned=(rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-5, 5)),
                goal_lat_deg=rng.uniform(-90, 90) if k % 3 else None,
                goal_lon_deg=rng.uniform(-180, 180) if k % 3 else None,
                flock=rng.randrange(0, 4),
                gps_hacc_m=rng.uniform(0, 5),
                mission_state=rng.randrange(0, 8),
            )
        out.append(msg.encode(m, KEYRING))
    return out


def _resign(body: bytes) -> bytes:
    return body + hmac.new(KEY, body, hashlib.sha256).digest()[: msg.TAG_BYTES]


def _mutate_frame(rng: random.Random, frame: bytes) -> tuple[str, bytes]:
    b = bytearray(frame)
    kind = rng.randrange(7)
    if kind == 0:
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return "bitflip", bytes(b)
    if kind == 1:
        b[rng.randrange(len(b))] = rng.randrange(256)
        return "byte", bytes(b)
    if kind == 2:
        return "truncated", bytes(b[: rng.randrange(len(b))])
    if kind == 3:
        return "extended", bytes(b) + rng.randbytes(rng.randint(1, 40))
    if kind == 4:
        cut = rng.randrange(len(b))
        return "spliced", bytes(b[:cut]) + rng.randbytes(rng.randint(0, 80))
    if kind == 5:
        # Random payload (and sometimes header fields) behind a valid tag: reaches
        # the range checks of the decoder.
        body = b[: -msg.TAG_BYTES]
        start = msg.HEADER_BYTES if rng.random() < 0.7 else 4
        for i in range(start, len(body)):
            if rng.random() < 0.3:
                body[i] = rng.randrange(256)
        return "resigned", _resign(bytes(body))
    return "valid", bytes(b)


def fuzz_frames(n: int, seed: int = 1) -> bool:
    rng = random.Random(seed)
    pool = _valid_frames(rng, 2000)
    verifier = msg.FrameVerifier(KEYRING)
    sources: Counter[str] = Counter()
    outcomes: Counter[str] = Counter()
    escaped: list[str] = []
    wrongly_accepted = 0
    t0 = time.perf_counter()
    for k in range(n):
        if k % 5 == 0:
            source, frame = "random", rng.randbytes(rng.randrange(0, 120))
        else:
            original = pool[rng.randrange(len(pool))]
            source, frame = _mutate_frame(rng, original)
            if frame == original:
                source = "valid"  # a mutation that changed nothing (a byte set to itself)
        sources[source] += 1
        try:
            result = verifier.accept(frame, NOW + k * 1e-4)
        except Exception:  # the whole point: nothing may escape
            escaped.append(f"{source} {frame.hex()}: {traceback.format_exc(limit=2)}")
            continue
        if isinstance(result, msg.Rejected):
            outcomes[result.reason] += 1
        else:
            outcomes["accepted"] += 1
            if source not in ("valid", "resigned"):
                wrongly_accepted += 1
    dt = time.perf_counter() - t0
    print(f"frames: {n} through FrameVerifier in {dt:.1f} s ({n / dt / 1e3:.0f} k frames/s)")
    print("  generated: " + ", ".join(f"{k} {v}" for k, v in sorted(sources.items())))
    print("  outcome:   " + ", ".join(f"{k} {v}" for k, v in outcomes.most_common()))
    print(f"  escaped exceptions: {len(escaped)}; accepted without a valid tag: {wrongly_accepted}")
    for e in escaped[:5]:
        print("   ", e)
    return not escaped and not wrongly_accepted


def _mutate_text(rng: random.Random, text: str) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        i = rng.randrange(len(lines))
        kind = rng.randrange(8)
        if kind == 0:
            del lines[i]
        elif kind == 1:
            lines.insert(i, lines[i])
        elif kind == 2:
            j = rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind in (3, 4) and "=" in lines[i]:
            key = lines[i].split("=", 1)[0]
            lines[i] = f"{key}= {rng.choice(ODD_VALUES)}"
        elif kind == 5 and lines[i]:
            pos = rng.randrange(len(lines[i]))
            lines[i] = lines[i][:pos] + chr(rng.randrange(32, 0x3000)) + lines[i][pos + 1 :]
        elif kind == 6:
            lines.insert(
                i, rng.choice(["[[uav]]", "[[fault]]", "[world]", "x = 1", 'kind = "loss"'])
            )
        else:
            lines = lines[:i]
    out = "\n".join(lines)
    if rng.random() < 0.05:
        out = out[: rng.randrange(len(out) + 1)]
    return out


INSERTED_LINES = ["[[uav]]", "[[fault]]", "[world]", "[defaults]", "x = 1", 'kind = "loss"']
FAULT_OPTIONS = [
    "loss:p=0.3",
    "burst:p_enter=0.1,p_exit=0.5",
    "latency:mean_s=1,jitter_s=0.5",
    "silent:uav=2,at_s=20",
    "starve:block_s=0.3,every_s=1",
    "gps_glitch:uav=1,at_s=1,jump_m=5",
]


def _mutate_option(rng: random.Random, text: str) -> str:
    chars = list(text)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(3)
        pos = rng.randrange(len(chars) + 1)
        if op == 0 and chars:
            del chars[min(pos, len(chars) - 1)]
        elif op == 1:
            chars.insert(pos, rng.choice(":;,=.-e0123456789abkzn "))
        elif chars:
            chars[min(pos, len(chars) - 1)] = rng.choice(":;,=x9")
    return "".join(chars)


def fuzz_texts(n: int, seed: int = 2) -> bool:
    rng = random.Random(seed)
    scenarios = [p.read_text() for p in sorted((ROOT / "scenarios").rglob("*.toml"))]
    scenarios = [t for t in scenarios if "[[uav]]" in t]
    profiles = [
        (p.read_text(), p.parent)
        for p in sorted((ROOT / "profiles").glob("*.toml"))
        if p.name.startswith(("uav", "field"))
    ]
    outcomes: Counter[str] = Counter()
    escaped: list[str] = []
    t0 = time.perf_counter()
    for k in range(n):
        pick = k % 3
        if pick == 0 or not profiles:
            text = _mutate_text(rng, rng.choice(scenarios))
            name, call = "scenario", (lambda t=text: load_scenario_text(t, "fuzz.toml"))
        elif pick == 1:
            base, where = rng.choice(profiles)
            text = _mutate_text(rng, base)
            name, call = "profile", (lambda t=text, d=where: load_profile_text(t, "fuzz.toml", d))
        else:
            text = _mutate_option(rng, ";".join(rng.sample(FAULT_OPTIONS, 2)))
            name, call = "fault option", (lambda t=text: parse_fault_option(t))
        try:
            call()
            outcomes[f"{name}: ok"] += 1
        except ConfigError:
            outcomes[f"{name}: ConfigError"] += 1
        except ValueError:
            outcomes[f"{name}: ValueError"] += 1
        except Exception:
            escaped.append(f"{name}: {text!r}\n{traceback.format_exc(limit=3)}")
    dt = time.perf_counter() - t0
    print(f"texts: {n} mutated files/options through the loaders in {dt:.1f} s")
    print("  outcome: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    print(f"  escaped exceptions: {len(escaped)}")
    for e in escaped[:5]:
        print("   ", e)
    return not escaped


def main() -> None:
    frames = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else FRAMES
    texts = int(sys.argv[2]) if len(sys.argv) > 2 and sys.argv[2].isdigit() else TEXTS
    ok = fuzz_frames(frames)
    ok = fuzz_texts(texts) and ok
    if not ok:
        raise SystemExit("fuzz: an exception escaped (see above)")


if __name__ == "__main__":
    main()
