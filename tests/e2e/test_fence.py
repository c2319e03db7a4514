"""Fences and rally points with pymavlink against the real process: the
field with a pond of `missions/field_with_pond.plan`, imported with
`trikepilot mission import`, uploaded as MAV_MISSION_TYPE_FENCE and
MAV_MISSION_TYPE_RALLY, downloaded the same after a SIGKILL the moment the
ACKs are in; a self-intersecting zone refused with the item named; and the
mission through the pond refused while the fence is on.
"""

import subprocess
import time

import pytest

from conftest import BIN, REPO, mark, mavlink, param_set, recv

INSTANCE = 80

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
MISSION = mavlink.MAV_MISSION_TYPE_MISSION


def read_list(path):
    """Items of a QGC WPL 110 file (a fence or rally list: no home)."""
    lines = [l for l in path.read_text().splitlines() if l.strip()]
    assert lines[0].startswith("QGC WPL 110")
    out = []
    for l in lines[1:]:
        f = l.split()
        out.append(dict(seq=int(f[0]), frame=int(f[2]), command=int(f[3]),
                        params=[float(v) for v in f[4:8]],
                        x=int(round(float(f[8]) * 1e7)), y=int(round(float(f[9]) * 1e7)),
                        z=float(f[10])))
    return out


def upload(conn, items, mtype, timeout=10.0):
    """Upload `items` as list `mtype`: the MISSION_ACK (or None)."""
    m0 = mark(conn)
    conn.mav.mission_count_send(conn.target_system, 1, len(items), mtype)
    seen = m0
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        conn.recv_match(blocking=True, timeout=0.2)
        new = conn.history[seen:]
        seen = len(conn.history)
        for m in new:
            t = m.get_type()
            if m.get_srcSystem() != conn.target_system:
                continue
            if t == "MISSION_REQUEST_INT":
                assert m.mission_type == mtype, m
                it = items[m.seq]
                p = it["params"]
                conn.mav.mission_item_int_send(conn.target_system, 1, m.seq, it["frame"], it["command"], 0, 1,
                                               p[0], p[1], p[2], p[3], it["x"], it["y"], it["z"], mtype)
            elif t == "MISSION_ACK" and m.mission_type == mtype:
                return m
    return None


def download(conn, mtype):
    m0 = mark(conn)
    conn.mav.mission_request_list_send(conn.target_system, 1, mtype)
    cnt = recv(conn, "MISSION_COUNT", 3.0, since=m0, cond=lambda m: m.mission_type == mtype)
    assert cnt is not None, "no MISSION_COUNT"
    out = []
    for seq in range(cnt.count):
        m1 = mark(conn)
        conn.mav.mission_request_int_send(conn.target_system, 1, seq, mtype)
        it = recv(conn, "MISSION_ITEM_INT", 2.0, since=m1, cond=lambda m, s=seq: m.seq == s)
        assert it is not None and it.mission_type == mtype, f"no item {seq}"
        out.append(dict(seq=it.seq, frame=it.frame, command=it.command,
                        params=[it.param1, it.param2, it.param3, it.param4], x=it.x, y=it.y, z=it.z))
    conn.mav.mission_ack_send(conn.target_system, 1, mavlink.MAV_MISSION_ACCEPTED, mtype)
    return out


def same(got, want):
    assert len(got) == len(want), f"{len(got)} items, expected {len(want)}"
    for g, w in zip(got, want):
        for k in ("seq", "frame", "command", "x", "y"):
            assert g[k] == w[k], f"item {w['seq']}: {k} = {g[k]}, expected {w[k]}"
        assert g["params"] == pytest.approx(w["params"], abs=1e-5)
        assert g["z"] == pytest.approx(w["z"], abs=1e-3)


def imported(tmp_path):
    fence, rally, mission = tmp_path / "f.waypoints", tmp_path / "r.waypoints", tmp_path / "m.waypoints"
    r = subprocess.run([str(BIN), "mission", "import", str(REPO / "missions" / "field_with_pond.plan"),
                        "-o", str(mission), "--fence", str(fence), "--rally", str(rally)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    return read_list(fence), read_list(rally), mission


def texts_after(conn, since, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        conn.recv_match(blocking=True, timeout=0.2)
    # Chunks of a long text follow each other: joined as they were split.
    return "".join(m.text for m in conn.history[since:] if m.get_type() == "STATUSTEXT")


def test_a_plans_fence_and_rally_points_upload_and_survive_a_sigkill(sitl_factory, tmp_path):
    fence, rally, _ = imported(tmp_path)
    assert len(fence) == 10 and len(rally) == 2
    s = sitl_factory(INSTANCE)
    s.start(wipe=True)
    c = s.connect()
    ack = upload(c, fence, FENCE)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
    ack = upload(c, rally, RALLY)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
    s.kill()  # the moment the ACK is in
    s.start()
    c = s.connect()
    same(download(c, FENCE), fence)
    same(download(c, RALLY), rally)
    assert len(download(c, MISSION)) == 1, "the mission is a list of its own"
    # Count 0 clears the fence; the rally points stay.
    ack = upload(c, [], FENCE)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert download(c, FENCE) == []
    same(download(c, RALLY), rally)
    s.stop()


def test_a_bad_fence_is_refused_and_a_mission_through_the_pond_too(sitl_factory, tmp_path):
    fence, _, mission_file = imported(tmp_path)
    s = sitl_factory(INSTANCE + 1)
    s.start(wipe=True)
    c = s.connect()
    # The pond's last two vertices swapped: a bow tie, refused by name.
    bow = [dict(it) for it in fence]
    bow[6], bow[7] = dict(bow[7], seq=6), dict(bow[6], seq=7)
    m0 = mark(c)
    ack = upload(c, bow, FENCE)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_INVALID, ack
    said = texts_after(c, m0)
    assert "Fence item 4 refused: edges 1 and 3 cross" in said, said
    assert download(c, FENCE) == []
    # The real fence, on, without routes: a mission through the pond is refused.
    assert upload(c, fence, FENCE).type == mavlink.MAV_MISSION_ACCEPTED
    assert param_set(c, "FENCE_ENABLE", 1) is not None
    assert param_set(c, "OA_TYPE", 0) is not None  # refuse, do not route
    home = (223190000, 873091000)
    through = [home, (223191000, 873091000), (223194500, 873091000)]
    items = [dict(seq=i, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=mavlink.MAV_CMD_NAV_WAYPOINT,
                  params=[0, 0, 0, 0], x=x, y=y, z=0.0) for i, (x, y) in enumerate(through)]
    m1 = mark(c)
    ack = upload(c, items, MISSION)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_INVALID, ack
    said = texts_after(c, m1)
    assert "the leg to item 2 crosses the exclusion polygon" in said, said
    s.stop()
