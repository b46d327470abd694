"""The emulated XBee: its API-frame codec, and its behaviour on real ptys through pyserial."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.radios.xbee_emulator import (
    FrameDecoder,
    XBeeEmulator,
    checksum,
    encode_frame,
    escape,
    main,
)

# --- codec -----------------------------------------------------------------------------


def test_checksum_matches_the_user_guide_examples() -> None:
    # AT command AP, frame id 1: 7E 00 04 08 01 41 50 65.
    assert checksum(bytes.fromhex("08014150")) == 0x65
    # TX status, frame id 1, success: 7E 00 03 89 01 00 75.
    assert checksum(bytes.fromhex("890100")) == 0x75
    assert encode_frame(bytes.fromhex("08014150"), escaped=False) == bytes.fromhex(
        "7E00040801415065"
    )


def test_escape_replaces_the_four_special_bytes() -> None:
    assert escape(bytes([0x7E, 0x7D, 0x11, 0x13, 0x12])) == bytes(
        [0x7D, 0x5E, 0x7D, 0x5D, 0x7D, 0x31, 0x7D, 0x33, 0x12]
    )


def test_escaped_frame_escapes_length_and_checksum_but_not_the_start() -> None:
    data = bytes(range(0x11))  # length 0x0011 must be escaped
    wire = encode_frame(data, escaped=True)
    assert wire[0] == 0x7E
    assert wire[1:4] == bytes([0x00, 0x7D, 0x31])
    assert 0x7E not in wire[1:] and 0x11 not in wire and 0x13 not in wire
    # Checksum that is itself a special byte: sum 0xFF - 0x7E = 0x81.
    wire = encode_frame(bytes([0x81]), escaped=True)
    assert wire == bytes([0x7E, 0x00, 0x01, 0x81, 0x7D, 0x5E])


def test_encode_refuses_empty_frame_data() -> None:
    with pytest.raises(ValueError, match="empty"):
        encode_frame(b"", escaped=True)


@given(
    frames=st.lists(st.binary(min_size=1, max_size=300), min_size=1, max_size=5),
    escaped=st.booleans(),
    chunk=st.integers(min_value=1, max_value=64),
)
def test_decoder_round_trips_any_frames_in_any_chunks(
    frames: list[bytes], escaped: bool, chunk: int
) -> None:
    wire = b"".join(encode_frame(f, escaped=escaped) for f in frames)
    decoder = FrameDecoder(escaped=escaped)
    out: list[bytes] = []
    for i in range(0, len(wire), chunk):
        out += decoder.feed(wire[i : i + chunk])
    assert out == frames
    assert decoder.bad_frames == 0


def test_decoder_drops_bad_checksum_and_skips_noise() -> None:
    good = encode_frame(b"\x08\x01NP", escaped=False)
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    decoder = FrameDecoder(escaped=False)
    assert decoder.feed(b"\x00\xffnoise" + bytes(bad) + good) == [b"\x08\x01NP"]
    assert decoder.bad_frames == 1


def test_escaped_decoder_resynchronises_on_a_start_delimiter() -> None:
    good = encode_frame(b"\x08\x01NP", escaped=True)
    decoder = FrameDecoder(escaped=True)
    assert decoder.feed(good[:4] + good) == [b"\x08\x01NP"]
    assert decoder.bad_frames == 1


# --- emulator on ptys ------------------------------------------------------------------


class Host:
    """A host on one emulated module: pyserial plus the codec, reading whole frames."""

    def __init__(self, path: str, *, escaped: bool) -> None:
        self.port = serial.Serial(path, 115200, timeout=0.05)
        self.escaped = escaped
        self.decoder = FrameDecoder(escaped=escaped)
        self.frames: list[bytes] = []

    def send(self, frame_data: bytes) -> None:
        self.port.write(encode_frame(frame_data, escaped=self.escaped))

    def read(self, n: int) -> list[bytes]:
        """The next ``n`` frames; fails after ~5 s without one (an upper bound, not a test)."""
        idle = 0
        while len(self.frames) < n and idle < 100:
            data = self.port.read(self.port.in_waiting or 1)
            idle = 0 if data else idle + 1
            self.frames += self.decoder.feed(data)
        got, self.frames = self.frames[:n], self.frames[n:]
        assert len(got) == n, f"expected {n} frames, got {got}"
        return got

    def at(self, command: str, frame_id: int = 1, value: bytes = b"") -> bytes:
        self.send(bytes([0x08, frame_id]) + command.encode() + value)
        (response,) = self.read(1)
        return response


@pytest.fixture
def emu3() -> Iterator[tuple[XBeeEmulator, list[Host]]]:
    with XBeeEmulator(3, escaped=True) as emu:
        hosts = [Host(p, escaped=True) for p in emu.ports]
        yield emu, hosts
        for h in hosts:
            h.port.close()


def test_emulator_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n_modules"):
        XBeeEmulator(0)
    with pytest.raises(ValueError, match="loss"):
        XBeeEmulator(2, loss=1.5)
    with pytest.raises(ValueError, match="latency_s"):
        XBeeEmulator(2, latency_s=-1)


def test_answers_at_commands_like_an_xbee3_802154(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    _, (h, _, _) = emu3
    assert h.at("AP") == b"\x88\x01AP\x00\x02"
    hv = h.at("HV", 2)
    assert hv[:5] == b"\x88\x02HV\x00" and hv[5] == 0x42  # XBee 3 hardware
    assert h.at("VR", 3)[5] >> 4 == 0x2  # 802.15.4 firmware family
    assert h.at("NP", 4) == b"\x88\x04NP\x00\x00\x6c"  # 108: short source, long dest
    assert h.at("MY", 5) == b"\x88\x05MY\x00\x00\x01"
    assert h.at("ZZ", 6) == b"\x88\x06ZZ\x02"  # invalid command
    assert h.at("NI", 7, b"uav7") == b"\x88\x07NI\x00"
    assert h.at("NI", 8) == b"\x88\x08NI\x00uav7"


def test_tx64_broadcast_becomes_rx16_on_the_others_and_status_to_the_sender(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    emu, (a, b, c) = emu3
    payload = bytes([0x7E, 0x7D, 0x11, 0x13]) + bytes(range(100))
    a.send(b"\x00\x05" + (0xFFFF).to_bytes(8, "big") + b"\x00" + payload)
    assert a.read(1) == [b"\x89\x05\x00"]
    for host in (b, c):
        # RX 16-bit: source MY of module 0 (1), RSSI, options 0x02 = broadcast.
        assert host.read(1) == [b"\x81\x00\x01\x28\x02" + payload]
    # The sender hears nothing of its own: its next frame is the answer to this command.
    assert a.at("AP", 9) == b"\x88\x09AP\x00\x02"
    assert emu.stats.delivered == 2


def test_transmit_request_0x10_gets_extended_status(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    _, (a, b, _) = emu3
    a.send(b"\x10\x07" + (0xFFFF).to_bytes(8, "big") + b"\xff\xfe\x00\x00" + b"hi")
    assert a.read(1) == [b"\x8b\x07\xff\xfe\x00\x00\x00"]
    assert b.read(1) == [b"\x81\x00\x01\x28\x02hi"]


def test_unicast_tx16_reaches_only_its_destination(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    _, (a, b, c) = emu3
    a.send(b"\x01\x03\x00\x03\x00to-c")  # to MY 3 = module 2
    assert a.read(1) == [b"\x89\x03\x00"]
    assert c.read(1) == [b"\x81\x00\x01\x28\x00to-c"]
    a.send(b"\x01\x04\x00\x09\x00nobody")
    assert a.read(1) == [b"\x89\x04\x01"]  # no ACK
    assert b.at("AP") == b"\x88\x01AP\x00\x02"  # b got nothing before this answer


def test_oversized_payload_gets_status_0x74(emu3: tuple[XBeeEmulator, list[Host]]) -> None:
    emu, (a, b, _) = emu3
    broadcast = b"\x00\x02" + (0xFFFF).to_bytes(8, "big") + b"\x00"
    a.send(broadcast + bytes(115))  # NP + 6 = 114 is the broadcast limit
    assert a.read(1) == [b"\x89\x02\x74"]
    a.send(broadcast + bytes(114))
    assert a.read(1) == [b"\x89\x02\x00"]
    assert b.read(1)[0][5:] == bytes(114)
    assert emu.stats.refused_too_large == 1


def test_jammed_module_gets_cca_failure_and_reaches_nobody(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    emu, (a, b, _) = emu3
    emu.jam(0)
    a.send(b"\x00\x01" + (0xFFFF).to_bytes(8, "big") + b"\x00x")
    assert a.read(1) == [b"\x89\x01\x02"]
    assert b.at("AP") == b"\x88\x01AP\x00\x02"  # nothing arrived before this answer
    emu.jam(0, None)
    a.send(b"\x00\x02" + (0xFFFF).to_bytes(8, "big") + b"\x00y")
    assert a.read(1) == [b"\x89\x02\x00"]
    with pytest.raises(IndexError):
        emu.jam(5)


def test_remote_at_command_is_answered_by_the_addressed_module(
    emu3: tuple[XBeeEmulator, list[Host]],
) -> None:
    _, (a, _, _) = emu3
    # Remote AT to 16-bit address 2 (module 1), asking SL.
    a.send(b"\x17\x0a" + b"\xff" * 8 + b"\x00\x02\x00SL")
    (response,) = a.read(1)
    assert response[:2] == b"\x97\x0a"
    assert response[2:6] == (0x0013A200).to_bytes(4, "big")
    assert response[10:12] == b"\x00\x02" and response[12:15] == b"SL\x00"
    assert response[15:] == response[6:10]  # SL answered is the module's own SL


def test_long_addresses_give_rx64_frames_and_np_102() -> None:
    with XBeeEmulator(2, escaped=False, short_addresses=False) as emu:
        a, b = (Host(p, escaped=False) for p in emu.ports)
        assert a.at("NP") == b"\x88\x01NP\x00\x00\x66"
        sl = a.at("SL", 2)[5:]
        a.send(b"\x00\x00" + (0xFFFF).to_bytes(8, "big") + b"\x00~}data")  # frame id 0
        assert b.read(1) == [b"\x80" + (0x0013A200).to_bytes(4, "big") + sl + b"\x28\x02~}data"]
        assert emu.max_payloads == [102, 102]
        a.port.close()
        b.port.close()


def test_encryption_lowers_np_to_95() -> None:
    with XBeeEmulator(1, encryption=True) as emu:
        assert emu.max_payloads == [95]


def _lossy_run(seed: int) -> tuple[list[bytes], int, int]:
    n = 400
    with XBeeEmulator(2, escaped=True, loss=0.3, seed=seed) as emu:
        a, b = (Host(p, escaped=True) for p in emu.ports)
        for i in range(n):
            a.send(b"\x00\x00" + (0xFFFF).to_bytes(8, "big") + b"\x00" + i.to_bytes(2, "big"))
        # The emulator handles a's frames in order, so this answer comes after all of them.
        a.at("AP")
        got = b.read(emu.stats.delivered)
        assert emu.stats.delivered + emu.stats.lost == n
        a.port.close()
        b.port.close()
        return got, emu.stats.delivered, emu.stats.lost


def test_loss_drops_a_seeded_share_of_deliveries() -> None:
    got, delivered, lost = _lossy_run(seed=7)
    assert 0.2 * 400 < lost < 0.4 * 400
    ids = [int.from_bytes(f[5:], "big") for f in got]
    assert ids == sorted(ids) and len(ids) == delivered
    again, _, _ = _lossy_run(seed=7)
    assert again == got
    other, _, _ = _lossy_run(seed=8)
    assert other != got


def test_unplug_makes_the_port_vanish(emu3: tuple[XBeeEmulator, list[Host]]) -> None:
    emu, (a, b, _) = emu3
    path = emu.ports[1]
    emu.unplug(1)
    assert not os.path.exists(path)
    with pytest.raises(OSError):
        _ = b.port.in_waiting
    with pytest.raises(serial.SerialException):
        b.port.write(b"x")
    # The others carry on.
    a.send(b"\x00\x01" + (0xFFFF).to_bytes(8, "big") + b"\x00x")
    assert a.read(1) == [b"\x89\x01\x00"]
    with pytest.raises(IndexError):
        emu.unplug(3)


def test_stop_ends_the_thread_and_closes_every_pty() -> None:
    emu = XBeeEmulator(2)
    emu.start()
    paths = emu.ports
    emu.stop()
    assert not any(t.name == "xbee-emulator" and t.is_alive() for t in threading.enumerate())
    assert not any(os.path.exists(p) for p in paths)
    emu.stop()  # idempotent
    with pytest.raises(RuntimeError):
        emu.start()


def test_main_prints_urls_and_runs_until_terminated() -> None:
    with subprocess.Popen(
        [sys.executable, "-m", "swarm_agent.radios.xbee_emulator", "--modules", "2"],
        stdout=subprocess.PIPE,
        text=True,
    ) as proc:
        try:
            assert proc.stdout is not None
            lines = [proc.stdout.readline().strip() for _ in range(2)]
            paths = [line.split("xbee://")[1].split("?")[0] for line in lines]
            assert lines[0].startswith("module 0: xbee:///dev/")
            assert all(os.path.exists(p) for p in paths)
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=10) == 0
        finally:
            if proc.poll() is None:
                proc.kill()


def test_main_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--modules", "0"])
    assert exc.value.code == 2
    assert "n_modules" in capsys.readouterr().err
