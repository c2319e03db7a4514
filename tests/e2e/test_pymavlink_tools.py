"""pymavlink's own tools against trikepilot's files and SITL: `mavwp`'s
waypoint loader (what MAVProxy's `wp load` / `wp save` and user scripts
use), `mavparm` for .parm files, and `mavlogdump.py` for telemetry logs.
"""

import json
import subprocess
import time

import pytest
from pymavlink import mavparm, mavwp

from conftest import BIN, REPO, make_sitl, mavlink, param_value, recv

INSTANCE = 12
MISSIONS = sorted((REPO / "missions").glob("*.waypoints"))


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("pymavlink_tools_sitl"), INSTANCE)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def vehicle(sitl):
    c = sitl.connect()
    yield c
    sitl.close_conn(c)


def trikepilot(*args, **kw):
    return subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True, **kw)


def upload(conn, loader):
    """Upload a MAVWPLoader's items the way MAVProxy does (it answers MISSION_REQUEST(_INT))."""
    n = loader.count()
    conn.mav.mission_count_send(conn.target_system, 1, n, mavlink.MAV_MISSION_TYPE_MISSION)
    while True:
        m = recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5)
        assert m is not None, "no MISSION_REQUEST or MISSION_ACK"
        if m.get_type() == "MISSION_ACK":
            return m.type
        w = loader.wp(m.seq)
        conn.mav.mission_item_int_send(
            conn.target_system, 1, w.seq, w.frame, w.command, w.current, w.autocontinue,
            w.param1, w.param2, w.param3, w.param4,
            int(round(w.x * 1e7)), int(round(w.y * 1e7)), w.z, mavlink.MAV_MISSION_TYPE_MISSION)


def download(conn, target_system):
    """Download the mission into a MAVWPLoader, converting as MAVProxy's wp module does."""
    loader = mavwp.MAVWPLoader(target_system=target_system, target_component=1)
    conn.mav.mission_request_list_send(conn.target_system, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    count = recv(conn, "MISSION_COUNT", 5)
    assert count is not None
    for seq in range(count.count):
        conn.mav.mission_request_int_send(conn.target_system, 1, seq, mavlink.MAV_MISSION_TYPE_MISSION)
        it = recv(conn, "MISSION_ITEM_INT", 5, cond=lambda m: m.seq == seq)
        assert it is not None, f"no item {seq}"
        loader.add(mavlink.MAVLink_mission_item_message(
            it.target_system, it.target_component, it.seq, it.frame, it.command, it.current,
            it.autocontinue, it.param1, it.param2, it.param3, it.param4,
            it.x * 1e-7, it.y * 1e-7, it.z, it.mission_type))
    conn.mav.mission_ack_send(conn.target_system, 1, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)
    return loader


def rows(text):
    """A WPL file's rows without the `current` column (the vehicle's state, not the file's)."""
    out = []
    for line in text.splitlines()[1:]:
        if line.strip() and not line.startswith("#"):
            f = line.split("\t")
            out.append(f[:1] + f[2:])
    return out


@pytest.mark.parametrize("mission", MISSIONS, ids=[p.stem for p in MISSIONS])
def test_mavwp_load_upload_download_save_round_trip(sitl, vehicle, mission, tmp_path):
    loader = mavwp.MAVWPLoader(target_system=sitl.sysid, target_component=1)
    n = loader.load(str(mission))
    assert n == len(rows(mission.read_text()))
    assert upload(vehicle, loader) == mavlink.MAV_MISSION_ACCEPTED
    back = download(vehicle, sitl.sysid)
    assert back.count() == n
    out = tmp_path / "saved.waypoints"
    back.save(str(out))
    assert rows(out.read_text()) == rows(mission.read_text())
    # The vehicle's own copy in its state directory (7 decimals) reads in mavwp too.
    # It is written in the background: wait for this mission to be there.
    path = sitl.state_dir / "mission.waypoints"
    deadline = time.monotonic() + 5
    while not (path.exists() and rows(path.read_text()) and len(rows(path.read_text())) == n):
        assert time.monotonic() < deadline, "the state directory's mission was not written"
        time.sleep(0.1)
    stored = mavwp.MAVWPLoader()
    assert stored.load(str(path)) == n
    assert [stored.wp(i).command for i in range(n)] == [back.wp(i).command for i in range(n)]


PLAN = {
    "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "cruiseSpeed": 2, "firmwareType": 3, "hoverSpeed": 5, "vehicleType": 10, "version": 2,
        "plannedHomePosition": [22.319, 87.3091, 40],
        "items": [
            {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 1, "frame": 3,
             "params": [0, 0, 0, None, 22.3191, 87.3091, 0], "Altitude": 0, "AltitudeMode": 1, "AMSLAltAboveTerrain": None},
            {"type": "SimpleItem", "autoContinue": True, "command": 178, "doJumpId": 2, "frame": 2,
             "params": [1, 1.5, -1, 0, 0, 0, 0]},
            {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 3, "frame": 3,
             "params": [0, 0, 0, None, 22.3191, 87.3093, 0], "Altitude": 0, "AltitudeMode": 1, "AMSLAltAboveTerrain": None},
            {"type": "SimpleItem", "autoContinue": True, "command": 177, "doJumpId": 4, "frame": 2,
             "params": [1, 1, 0, 0, 0, 0, 0]},
            {"type": "SimpleItem", "autoContinue": True, "command": 20, "doJumpId": 5, "frame": 2,
             "params": [0, 0, 0, 0, 0, 0, 0]},
        ],
    },
}


def test_plan_import_writes_what_mavwp_writes_and_the_vehicle_takes(sitl, vehicle, tmp_path):
    plan = tmp_path / "mission.plan"
    plan.write_text(json.dumps(PLAN))
    out = tmp_path / "mission.waypoints"
    r = trikepilot("mission", "import", plan, "-o", out)
    assert r.returncode == 0, r.stderr
    loader = mavwp.MAVWPLoader(target_system=sitl.sysid, target_component=1)
    assert loader.load(str(out)) == 6
    # Byte for byte what MAVProxy's `wp save` (mavwp) writes.
    again = tmp_path / "again.waypoints"
    loader.save(str(again))
    assert again.read_text() == out.read_text()
    assert trikepilot("mission", "check", out).returncode == 0
    assert upload(vehicle, loader) == mavlink.MAV_MISSION_ACCEPTED
    back = download(vehicle, sitl.sysid)
    # The DO_JUMP targets the first waypoint (doJumpId 1 = seq 1).
    assert back.wp(4).command == 177 and back.wp(4).param1 == 1
    assert abs(back.wp(3).y - 87.3093) < 1e-7


def test_plan_with_a_survey_is_refused_clearly(tmp_path):
    plan = dict(PLAN, mission=dict(PLAN["mission"], items=PLAN["mission"]["items"] + [
        {"type": "ComplexItem", "complexItemType": "survey", "version": 5}]))
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(plan))
    r = trikepilot("mission", "import", path)
    assert r.returncode != 0
    assert "ComplexItem (survey)" in r.stderr and "SimpleItem" in r.stderr, r.stderr


def test_params_export_reads_in_mavparm_and_loads_back(sitl, vehicle, tmp_path):
    out = tmp_path / "exported.parm"
    r = trikepilot("params", "export", "--from", REPO / "params" / "example-rover.parm", "-o", out)
    assert r.returncode == 0, r.stderr
    p = mavparm.MAVParmDict()
    assert p.load(str(out)) is not False
    expected = mavparm.MAVParmDict()
    expected.load(str(REPO / "params" / "example-rover.parm"))
    for name, value in expected.items():
        assert p[name] == pytest.approx(value), name
    # The vehicle's own state directory exports too, with a value set over MAVLink.
    vehicle.mav.param_set_send(vehicle.target_system, 1, b"WP_RADIUS", 1.75, mavlink.MAV_PARAM_TYPE_REAL32)
    assert recv(vehicle, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "WP_RADIUS") is not None
    assert param_value(vehicle, "WP_RADIUS") == pytest.approx(1.75)
    exported = None
    for _ in range(20):
        r = trikepilot("params", "export", "--from", sitl.state_dir)
        assert r.returncode == 0, r.stderr
        exported = r.stdout
        if "WP_RADIUS        1.75" in exported:
            break
        time.sleep(0.1)
    assert "WP_RADIUS        1.75" in exported, exported


def test_mavlogdump_reads_the_tlog(sitl_factory, tmp_path):
    tlog = tmp_path / "sitl.tlog"
    s = sitl_factory(INSTANCE + 1, extra=[f"--tlog={tlog}"])
    s.start(wipe=True)
    c = s.connect()
    assert recv(c, "GLOBAL_POSITION_INT", 5) is not None
    c.mav.param_set_send(c.target_system, 1, b"CRUISE_SPEED", 1.25, mavlink.MAV_PARAM_TYPE_REAL32)
    assert recv(c, "PARAM_VALUE", 3, cond=lambda m: m.param_id == "CRUISE_SPEED") is not None
    s.stop()
    assert tlog.exists() and tlog.stat().st_size > 0
    # Both directions are in the log: our PARAM_SET in, the vehicle's PARAM_VALUE out.
    r = subprocess.run(["mavlogdump.py", "--types", "PARAM_SET,PARAM_VALUE", str(tlog)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "PARAM_SET" in r.stdout and "1.25" in r.stdout, r.stdout[:2000]
    assert "PARAM_VALUE" in r.stdout, r.stdout[:2000]
    r = subprocess.run(["mavlogdump.py", "--types", "HEARTBEAT", str(tlog)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    heartbeats = [l for l in r.stdout.splitlines() if "HEARTBEAT" in l]
    assert heartbeats, r.stdout[:2000]
