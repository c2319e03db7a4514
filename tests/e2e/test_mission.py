"""Missions over MAVLink with a real process: the mission surviving a
restart and SIGKILL, and an upload to a SITL running as fast as it can,
timed by the ground station's clock. The protocol itself (upload, download,
errors, MISSION_CURRENT) and driving missions in AUTO, RTL and GUIDED are
tested on virtual time in `tests/mission_protocol.rs`.

The protocol is driven by hand here (not by a library's uploader) so that the
tests can drop items on purpose.
"""

import math
import time
from pathlib import Path

import pytest

from conftest import REPO, mark, mavlink, pump, recv

INSTANCE = 8
HOME = (22.3190, 87.3091)

R = mavlink  # MAV_MISSION_* results


# --- helpers ----------------------------------------------------------------


def read_wpl(path):
    """Items of a QGC WPL 110 file as dicts (item 0 = home)."""
    lines = [l for l in Path(path).read_text().splitlines() if l.strip()]
    assert lines[0].startswith("QGC WPL 110")
    items = []
    for l in lines[1:]:
        f = l.split()
        items.append(dict(
            seq=int(f[0]), frame=int(f[2]), command=int(f[3]),
            params=[float(x) for x in f[4:8]],
            x=int(round(float(f[8]) * 1e7)), y=int(round(float(f[9]) * 1e7)),
            z=float(f[10]), autocontinue=int(float(f[11])),
        ))
    return items


def waypoint(seq, lat, lon, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
             params=(0, 0, 0, 0), z=0.0):
    return dict(seq=seq, frame=frame, command=command, params=list(params),
                x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=z, autocontinue=1)


def send_item(conn, it, seq=None, as_int=True, current=0):
    seq = it["seq"] if seq is None else seq
    p = it["params"]
    if as_int:
        conn.mav.mission_item_int_send(conn.target_system, 1, seq, it["frame"], it["command"], current,
                                       it["autocontinue"], p[0], p[1], p[2], p[3], it["x"], it["y"], it["z"],
                                       mavlink.MAV_MISSION_TYPE_MISSION)
    else:
        conn.mav.mission_item_send(conn.target_system, 1, seq, it["frame"], it["command"], current,
                                   it["autocontinue"], p[0], p[1], p[2], p[3], it["x"] * 1e-7, it["y"] * 1e-7, it["z"],
                                   mavlink.MAV_MISSION_TYPE_MISSION)


def upload(conn, items, drop=lambda seq, nth: False, timeout=30.0, as_int=True):
    """Upload `items`; answer each MISSION_REQUEST(_INT) unless `drop(seq, nth_request_for_seq)`.
    Returns (MISSION_ACK or None, number of requests seen per seq)."""
    m0 = mark(conn)
    conn.mav.mission_count_send(conn.target_system, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    asked = {}
    seen = m0
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        conn.recv_match(blocking=True, timeout=0.2)
        new = conn.history[seen:]
        seen = len(conn.history)
        for m in new:
            t = m.get_type()
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.get_srcSystem() == conn.target_system:
                n = asked.get(m.seq, 0)
                asked[m.seq] = n + 1
                assert (m.target_system, m.target_component) == (conn.source_system, conn.source_component), \
                    f"{t} addressed to {m.target_system}/{m.target_component}"
                if m.seq < len(items) and not drop(m.seq, n):
                    send_item(conn, items[m.seq], as_int=as_int)
            elif t == "MISSION_ACK" and m.get_srcSystem() == conn.target_system \
                    and m.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
                return m, asked
    return None, asked


def download(conn, timeout_per_item=2.0, as_int=True):
    """Download the mission: list of dicts (item 0 = home)."""
    m0 = mark(conn)
    conn.mav.mission_request_list_send(conn.target_system, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    cnt = recv(conn, "MISSION_COUNT", 3.0, since=m0)
    assert cnt is not None, "no MISSION_COUNT after MISSION_REQUEST_LIST"
    assert (cnt.target_system, cnt.target_component) == (conn.source_system, conn.source_component)
    out = []
    for seq in range(cnt.count):
        for _attempt in range(3):
            m1 = mark(conn)
            if as_int:
                conn.mav.mission_request_int_send(conn.target_system, 1, seq, mavlink.MAV_MISSION_TYPE_MISSION)
                want = "MISSION_ITEM_INT"
            else:
                conn.mav.mission_request_send(conn.target_system, 1, seq, mavlink.MAV_MISSION_TYPE_MISSION)
                want = "MISSION_ITEM"
            it = recv(conn, want, timeout_per_item, since=m1, cond=lambda m, s=seq: m.seq == s)
            if it is not None:
                break
        assert it is not None, f"no {want} {seq}"
        x, y = (it.x, it.y) if as_int else (int(round(it.x * 1e7)), int(round(it.y * 1e7)))
        out.append(dict(seq=it.seq, frame=it.frame, command=it.command,
                        params=[it.param1, it.param2, it.param3, it.param4],
                        x=x, y=y, z=it.z, autocontinue=it.autocontinue, current=it.current))
    conn.mav.mission_ack_send(conn.target_system, 1, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)
    return out


def same_items(got, want):
    """Compare items 1.. (item 0 is home, replaced by the vehicle's home)."""
    assert len(got) == len(want), f"{len(got)} items, expected {len(want)}"
    for g, w in zip(got[1:], want[1:]):
        for k in ("seq", "frame", "command", "x", "y", "autocontinue"):
            assert g[k] == w[k], f"item {w['seq']}: {k} = {g[k]}, expected {w[k]}"
        for a, b in zip(g["params"], w["params"]):
            assert a == pytest.approx(b, abs=1e-5) or (math.isnan(a) and math.isnan(b)), f"item {w['seq']}: params {g['params']} vs {w['params']}"
        assert g["z"] == pytest.approx(w["z"], abs=1e-3)


# --- persistence -------------------------------------------------------------


def test_mission_survives_restart_and_sigkill(sitl_factory):
    s = sitl_factory(INSTANCE + 20)
    s.start(wipe=True)
    items = read_wpl(REPO / "missions" / "figure_eight.waypoints")
    c = s.connect()
    ack, _ = upload(c, items)
    assert ack.type == R.MAV_MISSION_ACCEPTED
    s.restart()  # SIGTERM
    same_items(download(s.connect()), items)
    time.sleep(0.5)
    s.kill()
    s.start()
    same_items(download(s.connect()), items)
    s.restart(wipe=True)
    assert len(download(s.connect())) == 1, "--wipe kept the mission"
    s.stop()


# --- upload to a SITL running as fast as it can ------------------------------

MAX_INSTANCE = 14


def test_upload_at_max_speedup_uses_the_ground_stations_clock(sitl_factory):
    """At --speedup MAX the vehicle lives ~4,000 s per second; the upload's
    retries (1 s) and timeout (6 s) must count the ground station's time, or
    every item would be re-requested many times and the upload would time
    out between two of pymavlink's items."""
    s = sitl_factory(MAX_INSTANCE, speedup="MAX")
    s.start(wipe=True)
    c = s.connect()
    # Telemetry rates are in vehicle time: at MAX they would bury pymavlink
    # (over 100,000 messages a second), so this client turns the streams off.
    for _ in range(3):
        c.mav.request_data_stream_send(c.target_system, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)
        pump(c, 0.2)
    items = [waypoint(0, *HOME)]
    for i in range(1, 301):
        items.append(waypoint(i, HOME[0] + (i // 20) * 1e-5, HOME[1] + (i % 20) * 1e-5))
    # The first request for item 7 is lost: the vehicle asks again after its
    # retry interval, once.
    ack, asked = upload(c, items, drop=lambda seq, nth: seq == 7 and nth == 0, timeout=60)
    assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED, f"upload at MAX: {ack}"
    assert asked.get(7) == 2, f"item 7 requested {asked.get(7)} times"
    repeated = {seq: n for seq, n in asked.items() if n > 1 and seq != 7}
    assert len(repeated) <= 3, f"items requested more than once: {repeated}"
    cnt_mark = mark(c)
    c.mav.mission_request_list_send(c.target_system, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    cnt = recv(c, "MISSION_COUNT", 3.0, since=cnt_mark)
    assert cnt is not None and cnt.count == len(items)
    s.stop()
