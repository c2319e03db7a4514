"""Hostile and broken input end to end: garbage, truncated frames, wrong
CRCs, floods and absurd values on every link while a mission runs; the
vehicle keeps driving, its memory stays bounded and nothing stored is lost.
And a kill-and-restart test: SIGKILL at random moments while parameters and
missions are being written; every restart finds the last complete state."""

import math
import os
import random
import socket
import struct
import threading
import time

import pytest

from conftest import (
    AUTO, REPO, command_long, mark, mavlink, param_read, param_set, param_value, pump, recv, set_mode_cmd,
)
from test_mission import download, read_wpl, same_items, upload, waypoint

INSTANCE = 31
KILL_INSTANCE = 32
SPEEDUP = 5
MISSION = REPO / "missions" / "square_20m.waypoints"


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def crc_frame(msgid, payload, sys=200, comp=1, seq=0):
    """A MAVLink 2 frame with a valid CRC (pymavlink's CRC_EXTRA table)."""
    from pymavlink.dialects.v20 import all as d
    from pymavlink.mavutil import x25crc
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, sys, comp, msgid & 0xFFFF, msgid >> 16)
    crc = x25crc(hdr[1:] + payload)
    extra = d.mavlink_map[msgid].crc_extra if msgid in d.mavlink_map else 0
    crc.accumulate(struct.pack("B", extra))
    return hdr + payload + struct.pack("<H", crc.crc)


def abuse(port, stop, counts):
    """One attacker on the TCP port: garbage, truncations, bad CRCs, floods, absurd values."""
    rnd = random.Random(port)
    while not stop.is_set():
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=2)
        except OSError:
            time.sleep(0.1)
            continue
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            t_end = time.monotonic() + 1.0
            while not stop.is_set() and time.monotonic() < t_end:
                kind = rnd.randrange(5)
                if kind == 0:  # garbage
                    s.sendall(bytes(rnd.randrange(256) for _ in range(512)))
                elif kind == 1:  # truncated frame
                    f = crc_frame(0, bytes(9))
                    s.sendall(f[: rnd.randrange(1, len(f))])
                elif kind == 2:  # wrong CRC
                    f = bytearray(crc_frame(0, bytes(9)))
                    f[-1] ^= 0x5A
                    s.sendall(bytes(f))
                elif kind == 3:  # flood of valid heartbeats and requests from another system
                    hb = crc_frame(0, struct.pack("<IBBBBB", 0, 6, 8, 0, 0, 3), sys=201)
                    s.sendall(hb * 200)
                else:  # absurd values: PARAM_SET NaN / inf, COMMAND_LONG with infinities, huge MISSION_COUNT from another system
                    name = b"CRUISE_SPEED".ljust(16, b"\0")
                    for v in (float("nan"), float("inf"), -1e38):
                        s.sendall(crc_frame(23, struct.pack("<fBB16sB", v, 32, 1, name, 9), sys=202))
                    s.sendall(crc_frame(76, struct.pack("<7fHBBB", *([float("inf")] * 7), 176, 32, 1, 0), sys=202))
                    s.sendall(crc_frame(44, struct.pack("<HBBB", 65535, 32, 1, 0), sys=202))
                counts[kind] = counts.get(kind, 0) + 1
                time.sleep(0.002)
        except OSError:
            pass
        finally:
            s.close()


def test_keeps_driving_under_attack(sitl_factory):
    udp_port = 14550 + 10 * INSTANCE + 5
    s = sitl_factory(INSTANCE, speedup=SPEEDUP, extra=["--mission", str(MISSION), "--link", f"udpin:127.0.0.1:{udp_port}"])
    s.start(wipe=True)
    c = s.connect()
    assert param_set(c, "CRUISE_SPEED", 2.0) is not None
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    m0 = mark(c)
    assert set_mode_cmd(c, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    pump(c, 1.0)
    rss0 = rss_kb(s.proc.pid)
    stop = threading.Event()
    counts = {}
    attackers = [threading.Thread(target=abuse, args=(s.tcp_port, stop, counts), daemon=True) for _ in range(2)]
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def udp_abuse():
        rnd = random.Random(7)
        while not stop.is_set():
            udp.sendto(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 600))), ("127.0.0.1", udp_port))
            udp.sendto(crc_frame(0, bytes(9)) * 10, ("127.0.0.1", udp_port))
            time.sleep(0.001)

    attackers.append(threading.Thread(target=udp_abuse, daemon=True))
    for a in attackers:
        a.start()
    try:
        # Attacked for the whole mission (48 s simulated, ~10 s at 5x).
        done = None
        rss_max = rss0
        t_end = time.monotonic() + 40.0
        while time.monotonic() < t_end and done is None:
            done = recv(c, "STATUSTEXT", 0.5, since=m0, cond=lambda m: "Mission complete" in m.text)
            rss_max = max(rss_max, rss_kb(s.proc.pid))
        pump(c, 0.5)
        reached = [m.seq for m in c.history[m0:] if m.get_type() == "MISSION_ITEM_REACHED"]
    finally:
        stop.set()
        for a in attackers:
            a.join(timeout=5)
        udp.close()
    assert s.alive(), "the vehicle died under attack"
    assert sum(counts.values()) > 100, f"the attack did not run: {counts}"
    # It drove the whole mission, in order, under attack.
    assert done is not None, f"mission not completed under attack; reached {reached}"
    assert reached == [1, 2, 3, 4], f"waypoints reached under attack: {reached}"
    hb = recv(c, "HEARTBEAT", 3.0)
    assert hb.custom_mode == AUTO and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert rss_max < rss0 + 30_000, f"memory grew from {rss0} kB to {rss_max} kB"
    # Nothing stored was changed by the absurd values, and the mission is intact.
    # The attack's flood of another system's heartbeats was routed to this
    # client too: on a loaded machine pymavlink still parses that backlog for
    # seconds after the attack, so the answer is given time to come through.
    pv = param_read(c, "CRUISE_SPEED", timeout=15.0)
    assert pv is not None, "no PARAM_VALUE for CRUISE_SPEED after the attack"
    assert pv.param_value == pytest.approx(2.0)
    same_items(download(c), read_wpl(MISSION))


def test_sigkill_while_writing_finds_the_last_complete_state(sitl_factory):
    """Even rounds kill well after the last confirmed write: exactly that state
    is found. Odd rounds kill at once, mid-write: the state found is one of the
    complete states written in that round (or the one before), never a torn one."""
    s = sitl_factory(KILL_INSTANCE)
    s.start(wipe=True)
    rnd = random.Random(11)
    values = [2.0]            # every CRUISE_SPEED confirmed so far, oldest first
    missions = [None]         # every mission confirmed so far
    exact = True
    for round_ in range(8):
        c = s.connect()
        found = param_value(c, "CRUISE_SPEED")
        got = download(c)
        if exact:
            assert found == pytest.approx(values[-1]), f"round {round_}: {found}, expected {values[-1]}"
            if missions[-1] is not None:
                same_items(got, missions[-1])
        else:
            assert any(abs(found - v) < 1e-4 for v in values[-12:]), f"round {round_}: {found} was never written"
            assert any(m is not None and len(m) == len(got) for m in missions[-2:]) or (missions[-2] is None and len(got) == 1), \
                f"round {round_}: mission of {len(got)} items was never written"
        assert not (s.state_dir / "mission.waypoints.bad").exists(), "a torn mission file was found"
        assert "cannot" not in s.log_text().split("===== start:")[-1], s.log_tail()
        for k in range(rnd.randrange(3, 10)):
            v = round(rnd.uniform(0.5, 4.0), 3)
            assert param_set(c, "CRUISE_SPEED", v) is not None
            values.append(v)
        n = rnd.randrange(5, 300)
        items = [waypoint(0, 22.319, 87.3091)] + [waypoint(i, 22.319 + i * 1e-5, 87.3091) for i in range(1, n)]
        ack, _ = upload(c, items)
        assert ack.type == mavlink.MAV_MISSION_ACCEPTED
        missions.append(items)
        exact = round_ % 2 == 0
        if exact:
            time.sleep(0.5)  # the background writer has long finished
        s.kill()
        s.start()
    s.stop()
