"""Attacks on a running agent over the radio: forged, altered, truncated, extended,
replayed, wrong-key, stale and future frames — FLOCAM and START/STOP/LAND — are each
dropped and counted by reason, and never change the neighbour table or the mission.
Key rotation: frames under either of two valid keys are accepted."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.factory import open_vehicle

ORIGIN = Origin(50.685, 10.938, 510.0)
KEY1 = bytes(range(32))
KEY2 = bytes(range(100, 132))
FLEET = msg.Keyring({1: KEY1})
EPOCH = 1.8e9
PARAMS = BehaviourParams(max_speed_mps=2.0)
BASE_ID = 0


def _wall() -> float:
    return EPOCH + asyncio.get_running_loop().time()


def _agent(medium: MemoryMedium, keyring: msg.Keyring = FLEET) -> Agent:
    cfg = AgentConfig(uav_id=1, origin=ORIGIN, goals_ne=((200.0, 0.0),), params=PARAMS)
    vehicle = open_vehicle("sim://?start=0,0&gps=ideal", ORIGIN, PARAMS)
    return Agent(cfg, vehicle, MemoryRadio(medium, 1), keyring, wall=_wall)


def _flocam(sender: int, message_id: int, dt_s: float = 0.0, north_m: float = 30.0) -> msg.Flocam:
    lat, lon, alt = ORIGIN.to_geodetic(north_m, 0.0, -10.0)
    return msg.Flocam(
        sender_id=sender,
        message_id=message_id,
        timestamp_s=_wall() + dt_s,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        velocity_ned=(0.5, 0.0, 0.0),
    )


def _service(command: msg.Command, message_id: int, dt_s: float = 0.0) -> msg.Service:
    return msg.Service(BASE_ID, message_id, _wall() + dt_s, command)


def _flip(frame: bytes, offset: int) -> bytes:
    b = bytearray(frame)
    b[offset] ^= 0x01
    return bytes(b)


def _attacks(good: bytes, make: Callable[[float], msg.Message]) -> list[tuple[str, str, bytes]]:
    """(name, expected rejection reason, frame) for one message type. ``good`` is a
    frame already accepted (so resending it is a replay); ``make(dt)`` a fresh message."""
    fresh = make(0.05)
    wrong_key = msg.Keyring({1: bytes(32)})
    other_id = msg.Keyring({9: KEY1})  # the right key under an id the fleet does not have
    n = len(good)
    return [
        ("forged with another key", "bad_tag", msg.encode(fresh, wrong_key)),
        ("unknown key id", "unknown_key", msg.encode(fresh, other_id)),
        ("altered header (sender id)", "bad_tag", _flip(msg.encode(fresh, FLEET), 4)),
        ("altered timestamp", "bad_tag", _flip(msg.encode(fresh, FLEET), 11)),
        ("altered payload", "bad_tag", _flip(msg.encode(fresh, FLEET), msg.HEADER_BYTES)),
        ("altered tag", "bad_tag", _flip(msg.encode(fresh, FLEET), n - 1)),
        ("truncated by one byte", "truncated", msg.encode(fresh, FLEET)[:-1]),
        ("truncated header", "truncated", msg.encode(fresh, FLEET)[:7]),
        ("empty", "truncated", b""),
        ("extended", "bad_length", msg.encode(fresh, FLEET) + b"\x00"),
        ("bad magic", "bad_magic", _flip(msg.encode(fresh, FLEET), 0)),
        ("bad version", "bad_version", _flip(msg.encode(fresh, FLEET), 1)),
        ("replayed", "replay", good),
        ("recorded two minutes ago", "stale", msg.encode(make(-120.0), FLEET)),
        ("from two minutes ahead", "future", msg.encode(make(120.0), FLEET)),
    ]


def _table_snapshot(agent: Agent) -> dict[int, tuple[int, float, tuple[float, float]]]:
    return {n.id: (n.message_id, n.received_s, n.position_ne) for n in agent.table}


async def _probe(agent: Agent, radio: MemoryRadio, name: str, reason: str, frame: bytes) -> None:
    """Send one attack frame; it must be dropped, counted, and change nothing."""
    before_counts = dict(agent.verifier.counts)
    table = _table_snapshot(agent)
    state, history = agent.mission.state, len(agent.mission.history)
    accepted = dict(agent.counters)
    await radio.send(frame)
    await asyncio.sleep(0.02)
    after = agent.verifier.counts
    assert after[reason] == before_counts[reason] + 1, name
    others = {k: v for k, v in after.items() if k != reason}
    assert others == {k: v for k, v in before_counts.items() if k != reason}, name
    assert _table_snapshot(agent) == table, name
    assert agent.mission.state is state and len(agent.mission.history) == history, name
    assert agent.counters == accepted, name


async def _until(pred: Callable[[], bool], limit_s: float = 60.0) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + limit_s
    while not pred():
        assert loop.time() < deadline, "condition not reached in time"
        await asyncio.sleep(0.05)


def test_bad_flocam_frames_are_dropped_counted_and_change_nothing() -> None:
    async def scenario() -> None:
        medium = MemoryMedium()
        agent = _agent(medium)
        radio = MemoryRadio(medium, 99)
        await radio.open()
        task = asyncio.create_task(agent.run())
        await _until(lambda: agent.mission.state is MissionState.AT_START)
        good = msg.encode(_flocam(7, 100), FLEET)
        await radio.send(good)
        await asyncio.sleep(0.02)
        assert agent.table.get(7) is not None and agent.counters.get("flocam") == 1
        for name, reason, frame in _attacks(good, lambda dt: _flocam(7, 101, dt, north_m=3.0)):
            await _probe(agent, radio, name, reason, frame)
        assert agent.table.get(7).position_ne[0] > 29.0  # type: ignore[union-attr]
        # A frame signed with the fleet key but claiming to come from the agent itself.
        before = dict(agent.verifier.counts)
        await radio.send(msg.encode(_flocam(1, 5, 0.06), FLEET))
        await asyncio.sleep(0.02)
        assert agent.counters.get("own_id") == 1 and agent.table.get(1) is None
        assert agent.verifier.counts == before
        agent.request_shutdown("test over")
        await task

    run_virtual(scenario())


def test_bad_start_stop_land_frames_are_never_acted_on() -> None:
    async def scenario() -> None:
        medium = MemoryMedium()
        agent = _agent(medium)
        radio = MemoryRadio(medium, 99)
        await radio.open()
        task = asyncio.create_task(agent.run())
        await _until(lambda: agent.mission.state is MissionState.AT_START)
        ids = iter(range(1, 1000))

        def legit(command: msg.Command) -> bytes:
            return msg.encode(_service(command, next(ids)), FLEET)

        async def attack_all(good: bytes, command: msg.Command) -> None:
            def make(dt: float) -> msg.Message:
                return _service(command, next(ids), dt)

            for name, reason, frame in _attacks(good, make):
                await _probe(agent, radio, f"{command.name}: {name}", reason, frame)

        # A legitimate STOP while waiting does nothing, but makes the replay case real.
        stop = legit(msg.Command.STOP)
        await radio.send(stop)
        await asyncio.sleep(0.02)
        await attack_all(stop, msg.Command.START)
        await attack_all(stop, msg.Command.LAND)
        assert agent.mission.state is MissionState.AT_START
        start = legit(msg.Command.START)  # the real thing works …
        await radio.send(start)
        await _until(lambda: agent.mission.state is MissionState.FLYING)
        await asyncio.sleep(2.0)
        await attack_all(start, msg.Command.STOP)  # … the fakes do not
        await attack_all(start, msg.Command.LAND)
        assert agent.mission.state is MissionState.FLYING
        await radio.send(legit(msg.Command.STOP))
        await _until(lambda: agent.mission.state is MissionState.AT_START)
        await _probe(agent, radio, "START replayed after STOP", "replay", start)
        await radio.send(legit(msg.Command.LAND))
        result = await task
        assert result.final_state is MissionState.DONE

    run_virtual(scenario())


def test_key_rotation_accepts_both_valid_keys_and_refuses_a_retired_one() -> None:
    async def scenario() -> None:
        medium = MemoryMedium()
        # Mid-rotation: the agent knows key 1 (old) and key 2 (new), sends with key 2.
        ring = msg.Keyring({1: KEY1, 2: KEY2}, send_key_id=2)
        agent = _agent(medium, ring)
        old, new = msg.Keyring({1: KEY1}), msg.Keyring({2: KEY2})
        retired = msg.Keyring({3: bytes(range(50, 82))})
        radio = MemoryRadio(medium, 99)
        listener = MemoryRadio(medium, 98)
        await radio.open()
        await listener.open()
        task = asyncio.create_task(agent.run())
        await _until(lambda: agent.mission.state is MissionState.AT_START)
        await radio.send(msg.encode(_flocam(7, 1), old))
        await radio.send(msg.encode(_flocam(8, 1), new))
        await asyncio.sleep(0.02)
        assert agent.table.get(7) is not None and agent.table.get(8) is not None
        await _probe(agent, radio, "retired key", "unknown_key", msg.encode(_flocam(9, 1), retired))
        # What the agent sends is under the new key: a node with only key 1 cannot read it.
        frame = await asyncio.wait_for(anext(listener.frames()), 5.0)
        assert frame[3] == 2
        assert isinstance(msg.FrameVerifier(new).accept(frame, _wall()), msg.Flocam)
        assert isinstance(msg.FrameVerifier(old).accept(frame, _wall()), msg.Rejected)
        agent.request_shutdown("test over")
        await task

    run_virtual(scenario())
