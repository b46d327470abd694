"""Real-time factor of the simulated world alone: physics, GPS and radio medium.

N UAVs hover (taken off through the model, no agents), each broadcasts one 100-byte
frame a second on the XBee loss model, and every radio's frames are drained. Runs in
virtual time and prints simulated seconds per wall second for N = 4, 16, 100, 1000.
Run: ``.venv/bin/python bench/bench_world.py``.
"""

from __future__ import annotations

import asyncio
import math
import time

from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec

ORIGIN = (47.397742, 8.545594, 488.0)


def make_world(n: int, seed: int = 0) -> SimWorld:
    side = math.ceil(math.sqrt(n))
    # 8 m grid: neighbours inside the 100 m range, so most frames reach many radios.
    specs = [
        VehicleSpec(id=k + 1, start_ne=(8.0 * (k // side), 8.0 * (k % side))) for k in range(n)
    ]
    return SimWorld(specs, ORIGIN, seed, packet_loss="xbee", keep_history=False)


async def broadcast_load(world: SimWorld, seconds: float) -> int:
    """Fly ``seconds`` of simulated time; returns the frames delivered."""
    loop = asyncio.get_running_loop()
    physics = asyncio.create_task(world.run())
    for i in range(world.n):
        world.vehicles.arm(i)
        world.vehicles.takeoff(i, 10.0)
    delivered = 0

    async def sender(i: int) -> None:
        radio = world.radio(i)
        await radio.open()
        await asyncio.sleep((i % 100) / 100.0)  # spread the senders over the second
        frame = bytes(100)
        while loop.time() < seconds:
            await radio.send(frame)
            await asyncio.sleep(1.0)

    async def drain(i: int) -> None:
        nonlocal delivered
        async for _ in world.radio(i).frames():
            delivered += 1

    drains = [asyncio.create_task(drain(i)) for i in range(world.n)]
    await asyncio.gather(*(sender(i) for i in range(world.n)))
    physics.cancel()
    for i in range(world.n):
        await world.radio(i).close()
    await asyncio.gather(*drains)
    return delivered


def main() -> None:
    print(f"{'UAVs':>6} {'sim s':>6} {'wall s':>7} {'RTF':>8} {'frames/s delivered':>19}")
    for n, seconds in ((4, 60.0), (16, 60.0), (100, 20.0), (1000, 5.0)):
        world = make_world(n)
        t0 = time.perf_counter()
        delivered = run_virtual(broadcast_load(world, seconds))
        wall = time.perf_counter() - t0
        rate = delivered / seconds
        print(f"{n:>6} {seconds:>6.0f} {wall:>7.2f} {seconds / wall:>8.1f} {rate:>19.0f}")


if __name__ == "__main__":
    main()
