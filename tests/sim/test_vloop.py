"""Virtual time: the clock jumps to the next timer; I/O and threads still work."""

from __future__ import annotations

import asyncio
import socket

import pytest

from swarm_agent.sim.vloop import VirtualTimeEventLoop, run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec

ORIGIN = (47.397742, 8.545594, 488.0)


def test_sleeping_costs_virtual_time_only() -> None:
    async def main() -> tuple[float, float, type]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await asyncio.sleep(3600.0)
        t1 = loop.time()
        await asyncio.sleep(0.25)
        return t1 - t0, loop.time() - t1, type(loop)

    hour, quarter, kind = run_virtual(main())
    assert hour == 3600.0
    assert quarter == pytest.approx(0.25, abs=1e-12)
    assert kind is VirtualTimeEventLoop


def test_timers_fire_in_order_at_their_virtual_times() -> None:
    async def main() -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        fired: list[tuple[str, float]] = []

        async def after(name: str, delay: float) -> None:
            await asyncio.sleep(delay)
            fired.append((name, loop.time()))

        loop.call_later(1.5, lambda: fired.append(("callback", loop.time())))
        await asyncio.gather(after("c", 3.0), after("a", 1.0), after("b", 2.0))
        return fired

    assert run_virtual(main()) == [("a", 1.0), ("callback", 1.5), ("b", 2.0), ("c", 3.0)]


def test_timeouts_use_virtual_time() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(5.0):
                await asyncio.sleep(60.0)
        return loop.time() - t0

    assert run_virtual(main()) == 5.0


def test_real_udp_sockets_work_in_virtual_time() -> None:
    async def main() -> list[bytes]:
        loop = asyncio.get_running_loop()
        received: asyncio.Queue[bytes] = asyncio.Queue()

        class Rx(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                received.put_nowait(data)

        rx, _ = await loop.create_datagram_endpoint(Rx, local_addr=("127.0.0.1", 0))
        port = rx.get_extra_info("sockname")[1]
        tx, _ = await loop.create_datagram_endpoint(
            asyncio.DatagramProtocol, remote_addr=("127.0.0.1", port)
        )
        got = []
        for k in range(3):
            tx.sendto(f"ping {k}".encode())
            await asyncio.sleep(1.0)  # a timer is pending, yet the datagram is served
            got.append(received.get_nowait())
        tx.close()
        rx.close()
        return got

    assert run_virtual(main()) == [b"ping 0", b"ping 1", b"ping 2"]


def test_socketpair_reader_wakes_without_timers() -> None:
    async def main() -> bytes:
        a, b = socket.socketpair()
        reader, writer = await asyncio.open_connection(sock=a)
        loop = asyncio.get_running_loop()
        loop.call_soon(b.send, b"hello\n")
        line = await reader.readline()
        writer.close()
        b.close()
        return line

    assert run_virtual(main()) == b"hello\n"


def test_executor_jobs_complete() -> None:
    async def main() -> int:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(None, sum, range(1000))

    assert run_virtual(main()) == 499500


def test_realtime_runs_on_a_normal_loop() -> None:
    async def main() -> type:
        await asyncio.sleep(0.001)
        return type(asyncio.get_running_loop())

    assert run_virtual(main, realtime=True) is not VirtualTimeEventLoop


def test_same_program_same_interleaving() -> None:
    async def main() -> list[tuple[int, float]]:
        loop = asyncio.get_running_loop()
        trace: list[tuple[int, float]] = []

        async def worker(k: int) -> None:
            for step in range(20):
                await asyncio.sleep(0.013 * (k + 1) + 0.001 * (step % 3))
                trace.append((k, loop.time()))

        await asyncio.gather(*(worker(k) for k in range(5)))
        return trace

    assert run_virtual(main()) == run_virtual(main())


def test_a_minute_of_four_vehicles_runs() -> None:
    """A 60 s mission of 4 UAVs in virtual time (speed is measured in bench/, not here)."""
    specs = [VehicleSpec(id=k + 1, start_ne=(0.0, 10.0 * k)) for k in range(4)]
    world = SimWorld(specs, ORIGIN, seed=1, packet_loss="xbee")

    async def main() -> float:
        loop = asyncio.get_running_loop()
        physics = asyncio.create_task(world.run())

        async def uav(i: int) -> None:
            v, r = world.vehicle(i), world.radio(i)
            await v.connect()
            await r.open()
            await v.wait_ready(5.0)
            await v.arm()
            await v.takeoff(10.0)
            tick = 0
            async for snap in v.telemetry():
                await v.set_position_setpoint((60.0, 10.0 * i, -10.0), 1.0)
                # PX4 takes OFFBOARD once setpoints have streamed for a second.
                if snap.flight_mode != "OFFBOARD" and tick >= 12:
                    await v.start_offboard()
                if tick % 10 == 0:
                    await r.send(bytes(100))
                tick += 1
                if loop.time() > 70.0:
                    break
            await v.land()

        await asyncio.gather(*(uav(i) for i in range(4)))
        physics.cancel()
        return loop.time()

    assert run_virtual(main()) > 70.0
    assert world.vehicles.pos[:, 0].min() > 45.0
    assert world.medium_stats.delivered > 0


def test_timers_due_at_the_same_instant_fire_in_the_order_set() -> None:
    async def main() -> list[int]:
        loop = asyncio.get_running_loop()
        fired: list[int] = []
        for k in range(50):
            loop.call_at(10.0, fired.append, k)
        await asyncio.sleep(11.0)
        return fired

    assert run_virtual(main()) == list(range(50))


def test_cancelled_timers_never_fire_and_are_purged() -> None:
    async def main() -> tuple[list[int], int]:
        loop = asyncio.get_running_loop()
        fired: list[int] = []
        handles = [loop.call_later(1.0 + k * 0.001, fired.append, k) for k in range(500)]
        for k, h in enumerate(handles):
            if k % 10:
                h.cancel()
        await asyncio.sleep(0.5)  # an iteration purges the mostly cancelled heap
        waiting = len(loop._timers)  # type: ignore[attr-defined]
        await asyncio.sleep(2.0)
        return fired, waiting

    fired, waiting = run_virtual(main())
    assert fired == list(range(0, 500, 10))
    assert waiting <= 60  # 50 live timers (and the sleep's own)


def test_an_exception_in_a_callback_reaches_the_handler_and_the_loop_goes_on() -> None:
    async def main() -> tuple[list[dict[str, object]], bool]:
        loop = asyncio.get_running_loop()
        seen: list[dict[str, object]] = []
        loop.set_exception_handler(lambda _loop, ctx: seen.append(ctx))
        after: list[bool] = []

        def boom() -> None:
            raise ValueError("boom")

        loop.call_soon(boom)
        loop.call_later(1.0, boom)
        loop.call_later(2.0, after.append, True)
        await asyncio.sleep(3.0)
        return seen, bool(after)

    seen, went_on = run_virtual(main())
    assert [type(c["exception"]) for c in seen] == [ValueError, ValueError]
    assert all("boom" in str(c["message"]) for c in seen)
    assert went_on


def test_debug_mode_runs_asyncios_own_loop_with_the_same_timers() -> None:
    async def main() -> tuple[list[str], float]:
        loop = asyncio.get_running_loop()
        fired: list[str] = []
        loop.call_later(2.0, fired.append, "b")
        loop.set_debug(True)  # timers set before the switch move to asyncio's heap
        loop.call_later(1.0, fired.append, "a")
        await asyncio.sleep(3.0)
        return fired, loop.time()

    fired, now = run_virtual(main())
    assert fired == ["a", "b"]
    assert now == 3.0


def test_a_worker_thread_wakes_the_loop_through_call_soon_threadsafe() -> None:
    async def main() -> str:
        loop = asyncio.get_running_loop()
        future: asyncio.Future[str] = loop.create_future()

        def work() -> None:
            loop.call_soon_threadsafe(future.set_result, "from the thread")

        import threading

        thread = threading.Thread(target=work)
        thread.start()
        try:
            return await asyncio.wait_for(future, timeout=None)
        finally:
            thread.join()

    assert run_virtual(main()) == "from the thread"
