"""Missions over MAVLink: upload/download, atomicity, errors, persistence,
and driving them in AUTO, RTL and GUIDED.

The protocol is driven by hand here (not by a library's uploader) so that the
tests can drop items, abandon uploads and send bad items on purpose.
"""

import math
import time
from pathlib import Path

import pytest

from conftest import (
    AUTO, GUIDED, HOLD, MANUAL, RTL, REPO, command_int, command_long, ensure_manual_disarmed,
    make_sitl, mark, mavlink, pump, recv, set_mode_cmd, wait_mode,
)

INSTANCE = 8          # protocol tests (real time)
DRIVE_INSTANCE = 9    # driving tests (faster than real time)
MISSIONS = sorted((REPO / "missions").glob("*.waypoints"))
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


def mission_ack(conn, since, timeout=5.0):
    return recv(conn, "MISSION_ACK", timeout, since=since,
                cond=lambda a: a.mission_type == mavlink.MAV_MISSION_TYPE_MISSION)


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


def square(n_side=4, size_deg=0.00018):
    items = [waypoint(0, *HOME)]
    pts = [(HOME[0] + size_deg, HOME[1]), (HOME[0] + size_deg, HOME[1] + size_deg),
           (HOME[0], HOME[1] + size_deg), HOME]
    for i, (la, lo) in enumerate(pts[:n_side]):
        items.append(waypoint(i + 1, la, lo))
    return items


def mission_current(conn, timeout=3.0, cond=lambda m: True, since=None):
    return recv(conn, "MISSION_CURRENT", timeout, cond=cond, since=since)


# --- protocol tests (one shared vehicle, real time) -------------------------


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("mission"), INSTANCE)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def conn(sitl):
    return sitl.connect()


@pytest.fixture
def vehicle(conn):
    ensure_manual_disarmed(conn)
    yield conn


@pytest.mark.parametrize("path", MISSIONS, ids=[p.stem for p in MISSIONS])
def test_round_trip_of_every_mission_file(vehicle, path):
    items = read_wpl(path)
    ack, _ = upload(vehicle, items)
    assert ack is not None, "no MISSION_ACK"
    assert ack.type == R.MAV_MISSION_ACCEPTED, f"upload of {path.name}: {ack.type}"
    got = download(vehicle)
    same_items(got, items)
    # Item 0 carries the vehicle's home.
    assert got[0]["x"] == int(round(HOME[0] * 1e7)) and got[0]["y"] == int(round(HOME[1] * 1e7))
    # Legacy MISSION_REQUEST is answered with MISSION_ITEM (float degrees).
    legacy = download(vehicle, as_int=False)
    assert len(legacy) == len(items)
    for g, w in zip(legacy[1:], items[1:]):
        assert abs(g["x"] - w["x"]) <= 80 and abs(g["y"] - w["y"]) <= 80  # one float32 ulp at 90°


def test_mission_current_reports_total_and_state(vehicle):
    items = square()
    ack, _ = upload(vehicle, items)
    assert ack.type == R.MAV_MISSION_ACCEPTED
    mc = mission_current(vehicle, cond=lambda m: m.total == len(items) - 1)
    assert mc is not None, "MISSION_CURRENT never showed the new total"
    assert mc.mission_state == mavlink.MISSION_STATE_NOT_STARTED


def test_five_thousand_items(vehicle):
    items = [waypoint(0, *HOME)]
    for i in range(1, 5001):
        items.append(waypoint(i, HOME[0] + (i // 100) * 1e-5, HOME[1] + (i % 100) * 1e-5))
    t0 = time.monotonic()
    ack, asked = upload(vehicle, items, timeout=120)
    dt = time.monotonic() - t0
    assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED, f"5000-item upload: {ack}"
    print(f"5001 items uploaded in {dt:.1f} s")
    cnt_mark = mark(vehicle)
    vehicle.mav.mission_request_list_send(vehicle.target_system, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    cnt = recv(vehicle, "MISSION_COUNT", 3.0, since=cnt_mark)
    assert cnt.count == 5001
    for seq in (1, 2500, 5000):
        m1 = mark(vehicle)
        vehicle.mav.mission_request_int_send(vehicle.target_system, 1, seq, mavlink.MAV_MISSION_TYPE_MISSION)
        it = recv(vehicle, "MISSION_ITEM_INT", 2.0, since=m1, cond=lambda m, s=seq: m.seq == s)
        assert it is not None and (it.x, it.y) == (items[seq]["x"], items[seq]["y"])


def test_dropped_items_are_re_requested(vehicle):
    items = read_wpl(REPO / "missions" / "lawnmower_survey.waypoints")
    # Ignore the first request for every third item.
    ack, asked = upload(vehicle, items, drop=lambda seq, nth: seq % 3 == 1 and nth == 0)
    assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED, f"{ack}"
    assert all(asked[s] >= 2 for s in range(1, len(items), 3)), f"re-requests: {asked}"
    same_items(download(vehicle), items)


def test_duplicate_items_are_ignored(vehicle):
    items = square()
    m0 = mark(vehicle)
    vehicle.mav.mission_count_send(vehicle.target_system, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    for it in items:
        req = recv(vehicle, "MISSION_REQUEST_INT", 3.0, since=m0, cond=lambda m, s=it["seq"]: m.seq == s)
        assert req is not None
        send_item(vehicle, it)
        send_item(vehicle, it)  # a retry crossing the next request
    ack = mission_ack(vehicle, m0)
    assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED, f"{ack}"
    pump(vehicle, 0.5)
    errors = [m for m in vehicle.history[m0:] if m.get_type() == "MISSION_ACK" and m.type != R.MAV_MISSION_ACCEPTED]
    assert not errors, f"duplicates answered with errors: {errors}"


def test_abandoned_upload_times_out_and_changes_nothing(vehicle):
    old = square()
    ack, _ = upload(vehicle, old)
    assert ack.type == R.MAV_MISSION_ACCEPTED
    m0 = mark(vehicle)
    vehicle.mav.mission_count_send(vehicle.target_system, 1, 10, mavlink.MAV_MISSION_TYPE_MISSION)
    recv(vehicle, "MISSION_REQUEST_INT", 3.0, since=m0)
    send_item(vehicle, waypoint(0, *HOME))
    send_item(vehicle, waypoint(1, HOME[0] + 0.001, HOME[1]))
    # ... and then the ground station goes away.
    ack = mission_ack(vehicle, m0, timeout=15)
    assert ack is not None, "abandoned upload never answered"
    assert ack.type == R.MAV_MISSION_OPERATION_CANCELLED, f"{ack.type}"
    same_items(download(vehicle), old)


BAD = [
    ("nan param1", dict(params=[float("nan"), 0, 0, 0]), R.MAV_MISSION_INVALID_PARAM1),
    ("negative acceptance radius", dict(params=[0, -1, 0, 0]), R.MAV_MISSION_INVALID_PARAM2),
    ("latitude out of range", dict(x=950_000_000), R.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude out of range", dict(y=-1_850_000_000), R.MAV_MISSION_INVALID_PARAM6_Y),
    ("takeoff", dict(command=mavlink.MAV_CMD_NAV_TAKEOFF), R.MAV_MISSION_UNSUPPORTED),
    ("unknown command number", dict(command=31999), R.MAV_MISSION_UNSUPPORTED),
    ("local frame", dict(frame=mavlink.MAV_FRAME_LOCAL_NED), R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("jump past the end", dict(command=mavlink.MAV_CMD_DO_JUMP, frame=2, params=[9, 1, 0, 0], x=0, y=0),
     R.MAV_MISSION_INVALID_PARAM1),
]


@pytest.mark.parametrize("name,change,result", BAD, ids=[b[0] for b in BAD])
def test_bad_item_gets_the_right_result(vehicle, name, change, result):
    old = square()
    ack, _ = upload(vehicle, old)
    assert ack.type == R.MAV_MISSION_ACCEPTED
    items = square()
    items[2].update(change)
    ack, _ = upload(vehicle, items)
    assert ack is not None, "no MISSION_ACK"
    assert ack.type == result, f"{name}: got {ack.type}, expected {result}"
    same_items(download(vehicle), old)


def test_no_space(vehicle):
    m0 = mark(vehicle)
    vehicle.mav.mission_count_send(vehicle.target_system, 1, 60000, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = mission_ack(vehicle, m0)
    assert ack is not None and ack.type == R.MAV_MISSION_NO_SPACE


def test_fence_and_rally_uploads_unsupported(vehicle):
    for t in (mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY):
        m0 = mark(vehicle)
        vehicle.mav.mission_count_send(vehicle.target_system, 1, 3, t)
        ack = recv(vehicle, "MISSION_ACK", 3.0, since=m0, cond=lambda a, t=t: a.mission_type == t)
        assert ack is not None and ack.type == R.MAV_MISSION_UNSUPPORTED


def test_second_ground_station_is_denied_mid_upload(sitl, vehicle):
    other = sitl.connect(source_system=254, source_component=190)
    try:
        m0 = mark(vehicle)
        vehicle.mav.mission_count_send(vehicle.target_system, 1, 5, mavlink.MAV_MISSION_TYPE_MISSION)
        assert recv(vehicle, "MISSION_REQUEST_INT", 3.0, since=m0) is not None
        m1 = mark(other)
        other.mav.mission_count_send(other.target_system, 1, 3, mavlink.MAV_MISSION_TYPE_MISSION)
        ack = recv(other, "MISSION_ACK", 3.0, since=m1,
                   cond=lambda a: (a.target_system, a.target_component) == (254, 190))
        assert ack is not None and ack.type == R.MAV_MISSION_DENIED, f"{ack}"
        # The first upload carries on.
        ack, _ = upload(vehicle, square())
        assert ack.type == R.MAV_MISSION_ACCEPTED
    finally:
        sitl.close_conn(other)


def test_clear_all_and_set_current(vehicle):
    ack, _ = upload(vehicle, square())
    assert ack.type == R.MAV_MISSION_ACCEPTED
    m0 = mark(vehicle)
    vehicle.mav.mission_set_current_send(vehicle.target_system, 1, 3)
    assert mission_current(vehicle, since=m0, cond=lambda m: m.seq == 3) is not None
    ack = command_long(vehicle, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 2, 0)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert command_long(vehicle, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 99, 0).result == mavlink.MAV_RESULT_DENIED
    m0 = mark(vehicle)
    vehicle.mav.mission_clear_all_send(vehicle.target_system, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    ack = mission_ack(vehicle, m0)
    assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED
    assert len(download(vehicle)) == 1  # only home
    assert mission_current(vehicle, cond=lambda m: m.mission_state == mavlink.MISSION_STATE_NO_MISSION) is not None
    ack = set_mode_cmd(vehicle, AUTO)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED, "AUTO accepted without a mission"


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


# --- driving (faster than real time) -----------------------------------------

SPEEDUP = 5


def drive_sitl(sitl_factory, mission=None):
    extra = ["--mission", str(mission)] if mission else []
    s = sitl_factory(DRIVE_INSTANCE, speedup=SPEEDUP, extra=extra)
    s.start(wipe=True)
    return s, s.connect()


def arm(conn):
    ack = command_long(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"arm: {ack}"


def position(conn, timeout=3.0):
    gp = recv(conn, "GLOBAL_POSITION_INT", timeout)
    assert gp is not None
    return gp.lat * 1e-7, gp.lon * 1e-7


def dist_m(a, b):
    dn = (a[0] - b[0]) * 111_320.0
    de = (a[1] - b[1]) * 111_320.0 * math.cos(math.radians(a[0]))
    return math.hypot(dn, de)


@pytest.mark.parametrize("name", ["square_20m", "figure_eight"])
def test_auto_reaches_every_waypoint_in_order(sitl_factory, name):
    path = REPO / "missions" / f"{name}.waypoints"
    items = read_wpl(path)
    s, c = drive_sitl(sitl_factory, path)
    try:
        arm(c)
        m0 = mark(c)
        assert set_mode_cmd(c, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
        sim_s = 150
        done = recv(c, "STATUSTEXT", sim_s / SPEEDUP, since=m0, cond=lambda m: "Mission complete" in m.text)
        assert done is not None, "no 'Mission complete'"
        pump(c, 1.5)
        reached = [m.seq for m in c.history[m0:] if m.get_type() == "MISSION_ITEM_REACHED"]
        nav = [it["seq"] for it in items[1:] if it["command"] == mavlink.MAV_CMD_NAV_WAYPOINT]
        assert reached == nav, f"reached {reached}, expected {nav}"
        texts = [m.text for m in c.history[m0:] if m.get_type() == "STATUSTEXT" and m.text.startswith("Reached waypoint")]
        assert texts == [f"Reached waypoint #{n}" for n in nav]
        mc = mission_current(c, cond=lambda m: m.mission_state == mavlink.MISSION_STATE_COMPLETE)
        assert mc is not None, "MISSION_CURRENT never said COMPLETE"
        # It holds at the end: speed settles to zero.
        pump(c, 2.0)
        hud = recv(c, "VFR_HUD", 2.0)
        assert hud.groundspeed < 0.1
        # Every waypoint passed within WP_RADIUS (closest approach from the position stream).
        track = [(m.lat * 1e-7, m.lon * 1e-7) for m in c.history[m0:] if m.get_type() == "GLOBAL_POSITION_INT"]
        for it in items[1:]:
            wp = (it["x"] * 1e-7, it["y"] * 1e-7)
            closest = min(dist_m(p, wp) for p in track)
            assert closest < 1.0 + 0.5, f"waypoint {it['seq']}: closest approach {closest:.2f} m"  # + stream spacing
    finally:
        s.stop()


def test_rtl_returns_within_a_metre_of_home(sitl_factory):
    s, c = drive_sitl(sitl_factory)
    try:
        home = position(c)
        arm(c)
        assert set_mode_cmd(c, GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
        target = (home[0] + 0.00015, home[1] + 0.0001)  # ~20 m away
        c.mav.set_position_target_global_int_send(0, c.target_system, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                  0b110111111000, int(target[0] * 1e7), int(target[1] * 1e7), 0,
                                                  0, 0, 0, 0, 0, 0, 0, 0)
        t_end = time.monotonic() + 60 / SPEEDUP
        while time.monotonic() < t_end and dist_m(position(c), target) > 1.5:
            pass
        assert dist_m(position(c), target) <= 1.5, "GUIDED target not reached"
        assert set_mode_cmd(c, RTL).result == mavlink.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 60 / SPEEDUP
        while time.monotonic() < t_end:
            hud = recv(c, "VFR_HUD", 2.0)
            if dist_m(position(c), home) < 1.0 and hud.groundspeed < 0.05:
                break
        pump(c, 1.0)
        d = dist_m(position(c), home)
        assert d < 1.0, f"RTL ended {d:.2f} m from home"
    finally:
        s.stop()


@pytest.mark.parametrize("how", ["position_target", "reposition", "mission_item_current_2", "local_ned"])
def test_guided_target_is_reached(sitl_factory, how):
    s, c = drive_sitl(sitl_factory)
    try:
        home = position(c)
        arm(c)
        if how != "reposition":
            assert set_mode_cmd(c, GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
        north, east = 15.0, -10.0
        target = (home[0] + north / 111_320.0, home[1] + east / (111_320.0 * math.cos(math.radians(home[0]))))
        lat, lon = int(round(target[0] * 1e7)), int(round(target[1] * 1e7))
        if how == "position_target":
            c.mav.set_position_target_global_int_send(0, c.target_system, 1, mavlink.MAV_FRAME_GLOBAL_INT,
                                                      0b110111111000, lat, lon, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        elif how == "local_ned":
            c.mav.set_position_target_local_ned_send(0, c.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED,
                                                     0b110111111000, north, east, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        elif how == "reposition":
            ack = command_int(c, mavlink.MAV_CMD_DO_REPOSITION, p1=-1, p2=mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                              x=lat, y=lon, frame=mavlink.MAV_FRAME_GLOBAL)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{ack}"
            assert wait_mode(c, GUIDED) is not None
        else:
            m0 = mark(c)
            c.mav.mission_item_int_send(c.target_system, 1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                        mavlink.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, lat, lon, 0,
                                        mavlink.MAV_MISSION_TYPE_MISSION)
            ack = mission_ack(c, m0)
            assert ack is not None and ack.type == R.MAV_MISSION_ACCEPTED, f"{ack}"
        t_end = time.monotonic() + 60 / SPEEDUP
        d = None
        while time.monotonic() < t_end:
            d = dist_m(position(c), target)
            hud = recv(c, "VFR_HUD", 2.0)
            if d < 1.0 and hud.groundspeed < 0.05:
                break
        assert d is not None and d < 1.0, f"{how}: stopped {d:.2f} m from the target"
    finally:
        s.stop()


def test_do_change_speed_is_tracked(sitl_factory):
    # A long straight leg, then change the speed mid-leg.
    items = [waypoint(0, *HOME), waypoint(1, HOME[0] + 0.0012, HOME[1])]  # ~133 m North
    s, c = drive_sitl(sitl_factory)
    try:
        ack, _ = upload(c, items)
        assert ack.type == R.MAV_MISSION_ACCEPTED
        arm(c)
        assert set_mode_cmd(c, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
        for speed in (1.5, 3.0):
            ack = command_long(c, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed, -1, 0)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            pump(c, 5.0 / SPEEDUP)  # settle
            m0 = mark(c)
            pump(c, 6.0 / SPEEDUP)
            speeds = [m.groundspeed for m in c.history[m0:] if m.get_type() == "VFR_HUD"]
            assert speeds, "no VFR_HUD"
            mean = sum(speeds) / len(speeds)
            assert abs(mean - speed) <= 0.1, f"DO_CHANGE_SPEED {speed}: mean speed {mean:.3f} m/s ({speeds})"
    finally:
        s.stop()


def test_item_out_of_sequence_without_upload(vehicle):
    ack, _ = upload(vehicle, square())
    assert ack.type == R.MAV_MISSION_ACCEPTED
    m0 = mark(vehicle)
    send_item(vehicle, waypoint(2, HOME[0] + 0.0001, HOME[1]))  # no MISSION_COUNT first
    ack = mission_ack(vehicle, m0)
    assert ack is not None and ack.type == R.MAV_MISSION_INVALID_SEQUENCE, f"{ack}"
    same_items(download(vehicle), square())


def test_guided_velocity_lapses_and_nav_controller_output(sitl_factory):
    s, c = drive_sitl(sitl_factory)
    try:
        arm(c)
        assert set_mode_cmd(c, GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
        mask = 0b110111000111  # velocity only
        deadline = time.monotonic() + 4.0 / SPEEDUP
        while time.monotonic() < deadline:  # refreshed for 4 s: 1 m/s North
            c.mav.set_position_target_local_ned_send(0, c.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, mask,
                                                     0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
            pump(c, 0.5 / SPEEDUP)
        hud = recv(c, "VFR_HUD", 2.0)
        assert hud.groundspeed > 0.7, f"velocity target not followed: {hud.groundspeed}"
        m0 = mark(c)
        # No refresh: the target lapses after 3 s, then the rover (no brakes,
        # no reverse by default) coasts down with the plant's slow pole.
        pump(c, 3.5 / SPEEDUP)
        assert set(m.custom_mode for m in c.history[m0:] if m.get_type() == "HEARTBEAT") == {GUIDED}
        pump(c, 8.0 / SPEEDUP)
        hud = recv(c, "VFR_HUD", 2.0)
        assert hud.groundspeed < 0.1, f"velocity target did not lapse: {hud.groundspeed}"
        # A position target far away, then NAV_CONTROLLER_OUTPUT reports it.
        home = position(c)
        target = (home[0] + 30 / 111_320.0, home[1])
        c.mav.set_position_target_global_int_send(0, c.target_system, 1, mavlink.MAV_FRAME_GLOBAL_INT,
                                                  0b110111111000, int(target[0] * 1e7), int(target[1] * 1e7), 0,
                                                  0, 0, 0, 0, 0, 0, 0, 0)
        pump(c, 1.0)
        nco = recv(c, "NAV_CONTROLLER_OUTPUT", 2.0)
        assert nco is not None
        assert abs(nco.wp_dist - dist_m(position(c), target)) < 3.0, f"{nco}"
        assert abs(((nco.target_bearing + 180) % 360) - 180) < 15, f"bearing to a point North: {nco.target_bearing}"
        # DO_CHANGE_SPEED works in GUIDED too.
        ack = command_long(c, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 1.2, -1, 0)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        pump(c, 4.0 / SPEEDUP)
        m1 = mark(c)
        pump(c, 3.0 / SPEEDUP)
        speeds = [m.groundspeed for m in c.history[m1:] if m.get_type() == "VFR_HUD"]
        assert speeds and abs(sum(speeds) / len(speeds) - 1.2) <= 0.1, f"{speeds}"
    finally:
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
