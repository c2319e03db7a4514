"""MAVSDK (the `mavsdk` wheel: the native library with its Python binding)
against SITL, as a user's script would use it. Every claim is checked on the
vehicle with a separate pymavlink link.

MAVSDK keeps its own wall-clock timeouts (heartbeat loss after 3 s, command
retries after 0.5 s), so these tests also prove trikepilot keeps them at a
speed-up.
"""

import math
import re
import subprocess
import sys
import time

import pytest

from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from conftest import (
    AUTO, GUIDED, HOLD, MANUAL, REPO, RTL, armed, drain, make_sitl, mavlink, param_value, recv, wait_mode,
)

INSTANCE = 11
SPEEDUP = 5
HOME = (22.3190, 87.3091)


def metres(lat1, lon1, lat2, lon2):
    north = (lat2 - lat1) * 111_320
    east = (lon2 - lon1) * 111_320 * math.cos(math.radians(lat1))
    return math.hypot(north, east)


def known(v):
    """MAVSDK reports NaN (or 0) for what it has not received yet."""
    return not math.isnan(v) and v != 0


def until(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.1)


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("mavsdk_sitl"), INSTANCE, speedup=SPEEDUP)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def vehicle(sitl):
    c = sitl.connect()
    yield c
    sitl.close_conn(c)


@pytest.fixture(scope="module")
def system(sitl):
    """A MAVSDK ground station connected as a client, as its docs say."""
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"tcpout://127.0.0.1:{sitl.tcp_port}")
    s = m.first_autopilot(10.0)
    assert s is not None, "MAVSDK found no autopilot"
    yield s
    m.destroy()


@pytest.fixture(scope="module")
def plugins(system):
    return dict(telemetry=Telemetry(system), action=Action(system), param=Param(system),
                mission_raw=MissionRaw(system))


def test_identity_and_telemetry(system, plugins, sitl):
    assert system.is_connected()
    assert system.get_system_id() == sitl.sysid
    assert system.autopilot_type() == Autopilot.ARDUPILOT
    t = plugins["telemetry"]
    pos = until(lambda: known((p := t.position()).latitude_deg) and p, 5, "a position")
    assert metres(HOME[0], HOME[1], pos.latitude_deg, pos.longitude_deg) < 1.0
    assert t.armed() is False
    until(lambda: t.flight_mode() == FlightMode.MANUAL, 5, "flight mode MANUAL")
    batt = until(lambda: known((b := t.battery()).voltage_v) and b, 5, "a battery voltage")
    assert batt.voltage_v == pytest.approx(48.0, abs=0.5)
    home = until(lambda: known((h := t.home()).latitude_deg) and h, 5, "home")
    assert metres(HOME[0], HOME[1], home.latitude_deg, home.longitude_deg) < 0.1
    # Still connected after several seconds: heartbeats keep MAVSDK's 3 s watchdog happy.
    time.sleep(3.5)
    assert system.is_connected()


def test_params_get_and_set(plugins, vehicle):
    p = plugins["param"]
    assert p.get_param_float("CRUISE_SPEED") == pytest.approx(2.0)
    p.set_param_float("CRUISE_SPEED", 1.75)
    assert param_value(vehicle, "CRUISE_SPEED") == pytest.approx(1.75)
    assert p.get_param_float("CRUISE_SPEED") == pytest.approx(1.75)
    # Integers in ArduPilot's encoding (the value as a float, not its bytes).
    assert p.get_param_int("FS_ACTION") == 2
    p.set_param_int("FS_ACTION", 1)
    assert param_value(vehicle, "FS_ACTION") == 1
    assert p.get_param_int("FS_ACTION") == 1
    p.set_param_int("FS_ACTION", 2)
    p.set_param_float("CRUISE_SPEED", 2.0)


def square_items():
    items = []
    lines = (REPO / "missions" / "square_20m.waypoints").read_text().splitlines()[1:]
    for line in lines:
        f = line.split()
        items.append(MissionItem(
            seq=int(f[0]), frame=int(f[2]), command=int(f[3]), current=int(f[0]) == 0,
            autocontinue=int(f[11]), param1=float(f[4]), param2=float(f[5]), param3=float(f[6]),
            param4=float(f[7]), x=round(float(f[8]) * 1e7), y=round(float(f[9]) * 1e7), z=float(f[10]),
            mission_type=0,
        ))
    return items


def test_mission_raw_upload_download_and_start_to_the_end(plugins, vehicle):
    mr, t, a = plugins["mission_raw"], plugins["telemetry"], plugins["action"]
    items = square_items()
    mr.upload_mission(items)
    got = mr.download_mission()
    key = lambda i: (i.seq, i.frame, i.command, i.x, i.y, i.param1, i.param2, i.autocontinue)  # noqa: E731
    assert [key(i) for i in got] == [key(i) for i in items]

    progress = []
    handle = mr.subscribe_mission_progress(lambda p, _: progress.append((p.current, p.total)))
    try:
        a.arm()
        until(lambda: t.armed(), 5, "armed")
        m0 = len(vehicle.history)
        mr.start_mission()
        assert wait_mode(vehicle, AUTO, timeout=5) is not None
        # 48 s of simulated driving at 5x. MAVSDK's mission progress reaches
        # current == total ("finished") after the last MISSION_ITEM_REACHED and
        # MISSION_CURRENT's mission_state COMPLETE.
        until(lambda: drain(vehicle) or (progress and progress[-1][0] == progress[-1][1] > 0), 30,
              f"MAVSDK to see the mission finished (progress {progress[-3:]})")
    finally:
        mr.unsubscribe_mission_progress(handle)
    reached = [m.seq for m in vehicle.history[m0:] if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached[-4:] == [1, 2, 3, 4], reached
    pos = t.position()
    assert metres(HOME[0], HOME[1], pos.latitude_deg, pos.longitude_deg) < 2.5


def test_action_hold_rtl_goto_and_disarm(plugins, vehicle):
    a, t = plugins["action"], plugins["telemetry"]
    if not t.armed():
        a.arm()
    until(lambda: t.armed(), 5, "armed")
    a.hold()
    hb = wait_mode(vehicle, HOLD, timeout=5)
    # Still armed: DO_SET_MODE's SAFETY_ARMED bit is not an arm or disarm request.
    assert hb is not None and armed(hb)

    start = t.position()
    target = (start.latitude_deg + 15 / 111_320, start.longitude_deg)
    a.goto_location(target[0], target[1], start.absolute_altitude_m, 0.0)
    assert wait_mode(vehicle, GUIDED, timeout=5) is not None
    until(lambda: t.flight_mode() == FlightMode.OFFBOARD, 5, "MAVSDK to show GUIDED (as OFFBOARD)")
    until(lambda: metres(*target, t.position().latitude_deg, t.position().longitude_deg) < 2.0, 20,
          "the rover to reach the goto target")

    a.return_to_launch()
    assert wait_mode(vehicle, RTL, timeout=5) is not None
    until(lambda: t.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5, "MAVSDK to show RTL")
    until(lambda: metres(HOME[0], HOME[1], t.position().latitude_deg, t.position().longitude_deg) < 2.5, 25,
          "the rover to return home")

    a.hold()
    a.disarm()
    until(lambda: not t.armed(), 5, "disarmed")
    hb = recv(vehicle, "HEARTBEAT", 5, cond=lambda h: not armed(h))
    assert hb is not None and hb.custom_mode == HOLD
    # Back to where a user starts.
    vehicle.mav.command_long_send(vehicle.target_system, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                  mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL, 0, 0, 0, 0, 0)
    assert wait_mode(vehicle, MANUAL, timeout=5) is not None


def test_the_documented_script_drives_the_mission(sitl_factory, tmp_path):
    """docs/ground-stations.md's MAVSDK script, run as it is written there."""
    doc = (REPO / "docs" / "ground-stations.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, re.S)
    assert len(blocks) == 1, "expected one Python block in docs/ground-stations.md"
    script = tmp_path / "drive.py"
    script.write_text(blocks[0])
    s = sitl_factory(INSTANCE + 2, speedup=SPEEDUP)
    s.start(wipe=True)
    c = s.connect()
    r = subprocess.run([sys.executable, str(script), f"tcpout://127.0.0.1:{s.tcp_port}",
                        str(REPO / "missions" / "square_20m.waypoints")],
                       capture_output=True, text=True, timeout=60, cwd=str(REPO))
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    m = re.search(r"mission finished at ([-\d.]+), ([-\d.]+)", r.stdout)
    assert m, r.stdout[-2000:]
    assert metres(HOME[0], HOME[1], float(m.group(1)), float(m.group(2))) < 2.5
    # The script ends in HOLD, disarmed.
    assert recv(c, "HEARTBEAT", 5, cond=lambda h: not armed(h) and h.custom_mode == HOLD) is not None


def test_geofence_and_rally_points_upload_download_and_clear(system, plugins, vehicle):
    """MAVSDK's geofence plugin and MissionRaw's rally points: the field with
    a pond, uploaded, seen on the vehicle, downloaded, cleared."""
    from mavsdk.plugins.geofence import Circle, FenceType, Geofence, GeofenceData, Point, Polygon
    from test_fence import FENCE, RALLY, download

    def square(lat0, lon0, dlat, dlon, kind):
        return Polygon(points=[Point(lat0, lon0), Point(lat0, lon0 + dlon),
                               Point(lat0 + dlat, lon0 + dlon), Point(lat0 + dlat, lon0)],
                       fence_type=kind)

    field = square(22.3185, 87.3086, 0.001, 0.001, FenceType.INCLUSION)
    pond = square(22.3192, 87.3090, 0.0002, 0.0002, FenceType.EXCLUSION)
    tree = Circle(point=Point(22.3190, 87.3094), radius=5.0, fence_type=FenceType.EXCLUSION)
    gf = Geofence(system)
    gf.upload_geofence(GeofenceData(polygons=[field, pond], circles=[tree]))
    items = download(vehicle, FENCE)
    assert [i["command"] for i in items] == [5001] * 4 + [5002] * 4 + [5004], items
    assert items[0]["params"][0] == 4 and items[8]["params"][0] == pytest.approx(5.0)
    assert (items[4]["x"], items[4]["y"]) == (223192000, 873090000)
    # MAVSDK reads it back as it sent it.
    back = plugins["mission_raw"].download_geofence()
    assert [i.command for i in back] == [5001] * 4 + [5002] * 4 + [5004]
    rally = [MissionItem(seq=k, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=5100, current=0,
                         autocontinue=1, param1=0, param2=0, param3=0, param4=0,
                         x=round(lat * 1e7), y=round(lon * 1e7), z=0.0, mission_type=2)
             for k, (lat, lon) in enumerate([(22.3190, 87.3087), (22.3194, 87.3095)])]
    plugins["mission_raw"].upload_rally_points(rally)
    got = download(vehicle, RALLY)
    assert [(i["x"], i["y"]) for i in got] == [(r.x, r.y) for r in rally]
    gf.clear_geofence()
    assert download(vehicle, FENCE) == []
