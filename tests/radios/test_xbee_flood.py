"""The XBee path under a flood: emulated modules (in their own process) sharing a
250 kbit/s channel; module 0's host writes junk TX requests as fast as it can (another
process), module 2 sends genuine frames at 10 Hz through the real digi-xbee code, and
module 1's XBeeRadio listens. The air, not the receiver, limits the flood."""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
import sys

import pytest

from swarm_agent.radios.xbee import XBeeRadio
from swarm_agent.radios.xbee_emulator import AIR_OVERHEAD_BYTES

AIR_KBPS = 250.0
FLOOD_S = 3.0
FLOOD_PAYLOAD = 66

# Writes TX-16 broadcast requests (frame id 0: no status) of random 66-byte payloads to
# a module's port, flat out, for FLOOD_S seconds; prints how many.
FLOOD_SCRIPT = """
import os, sys, time
from swarm_agent.radios.xbee_emulator import TX_16, encode_frame
fd = os.open(sys.argv[1], os.O_WRONLY | os.O_NOCTTY)
end = time.monotonic() + float(sys.argv[2])
n = 0
while time.monotonic() < end:
    frame = bytes((TX_16, 0, 0xFF, 0xFF, 0)) + os.urandom(66)
    os.write(fd, encode_frame(frame, escaped=True))
    n += 1
print(n, flush=True)
"""


def start_emulator() -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "swarm_agent.radios.xbee_emulator", "--modules", "3"]
    return subprocess.Popen([*argv, "--air-kbps", str(AIR_KBPS)], stdout=subprocess.PIPE, text=True)


pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ptys")


async def test_a_flooding_module_is_held_to_the_air_rate_and_genuine_frames_get_through() -> None:
    emu = start_emulator()
    try:
        assert emu.stdout is not None
        urls = [re.sub(r"^module \d+: ", "", emu.stdout.readline().strip()) for _ in range(3)]
        ports = [u.removeprefix("xbee://").split("?")[0] for u in urls]
        rx, tx = XBeeRadio(ports[1]), XBeeRadio(ports[2])
        await asyncio.gather(rx.open(), tx.open())
        loop = asyncio.get_running_loop()
        got: list[tuple[float, bytes]] = []
        lateness: list[float] = []

        async def listen() -> None:
            async for f in rx.frames():
                got.append((loop.time(), f))

        async def ticker() -> None:
            t = loop.time()
            while True:
                t += 0.1
                await asyncio.sleep(t - loop.time())
                lateness.append(loop.time() - t)

        listener = asyncio.create_task(listen())
        tick = asyncio.create_task(ticker())
        flood = await asyncio.create_subprocess_exec(
            sys.executable,
            "-c",
            FLOOD_SCRIPT,
            ports[0],
            str(FLOOD_S),
            stdout=asyncio.subprocess.PIPE,
            env={**os.environ},
        )
        await asyncio.sleep(0.3)
        t0 = loop.time()
        sent = failed = 0
        confirmed: set[bytes] = set()
        for k in range(25):  # 2.5 s at 10 Hz
            try:
                frame = b"GENUINE" + k.to_bytes(2, "little") + bytes(57)
                await tx.send(frame)
                sent += 1
                confirmed.add(frame)
            except Exception:
                failed += 1  # CCA failure, or (loaded machine) its TX status came late
            await asyncio.sleep(0.1)
        t1 = loop.time()
        out, _ = await flood.communicate()
        offered = int(out.decode().split()[0])
        await asyncio.sleep(0.3)
        tick.cancel()
        listener.cancel()
        await asyncio.gather(rx.close(), tx.close())
    finally:
        emu.terminate()
        emu.wait(timeout=10)
    window = [f for t, f in got if t0 <= t <= t1]
    genuine = {f for _, f in got if f.startswith(b"GENUINE")}
    capacity = AIR_KBPS * 1000 / 8 / (FLOOD_PAYLOAD + AIR_OVERHEAD_BYTES)  # frames/s
    rate = len(window) / (t1 - t0)
    lateness.sort()
    p99 = lateness[int(0.99 * (len(lateness) - 1))]
    print(
        f"\nxbee: flooder offered {offered / FLOOD_S:.0f} frames/s; receiver got {rate:.0f}/s "
        f"(channel capacity {capacity:.0f}/s); genuine sent {sent} (+{failed} refused by a "
        f"busy channel), heard {len(genuine)}; timer lateness p99 {p99 * 1000:.1f} ms"
    )
    assert offered / FLOOD_S > 2 * capacity  # the flooder offered more than the air carries
    assert rate <= 1.1 * capacity  # the air, not the receiver, limits what arrives
    assert p99 < 0.25  # the flood does not block the receiver's event loop (loaded CI: wide)
    # The channel is shared: the flooder takes most of it, but contention is fair, so a
    # genuine frame waits behind the flood instead of failing; one that does fail its
    # clear-channel check is heard by the sender as a failed send (counted), not as
    # silence. A frame the channel took can still be lost at the receiver, as on a real
    # module: when its host reads slower than the air delivers (a loaded machine), the
    # receiving module's serial buffer overflows and drops frames, genuine ones too.
    assert sent >= 1
    heard = len(confirmed & genuine)
    assert heard >= 0.5 * len(confirmed), (heard, len(confirmed))  # most confirmed arrive
    assert len(genuine) <= sent + failed  # nothing heard that was not sent
    assert tx.stats.send_failures == failed
