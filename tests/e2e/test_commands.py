"""Commands: one COMMAND_ACK each, addressed to the sender; results; TIMESYNC; home."""

import math

import pytest

from conftest import (
    close, ensure_manual_disarmed, make_sitl, mark, mavlink, recv, result_name,
    send_command_int, send_command_long, single_ack, statustext_after,
)

INSTANCE = 3
HOME = (47.397742, 8.545594, 488.0, 0.0)


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("commands"), INSTANCE, home=HOME)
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
    ensure_manual_disarmed(conn)


def send(conn, transport, cmd, *params, target_component=1):
    """Send `cmd` with params 1..7 as COMMAND_LONG or COMMAND_INT (params 5/6 as ×1e7 integers)."""
    p = list(params) + [0.0] * (7 - len(params))
    if transport == "long":
        send_command_long(conn, cmd, *p, target_component=target_component)
    else:
        send_command_int(conn, cmd, p[0], p[1], p[2], p[3], int(round(p[4] * 1e7)), int(round(p[5] * 1e7)), p[6],
                         target_component=target_component)


def ack_for(conn, transport, cmd, *params, settle=0.6):
    m0 = mark(conn)
    send(conn, transport, cmd, *params)
    return single_ack(conn, cmd, m0, settle=settle), m0


TRANSPORTS = ["long", "int"]


# --- addressing --------------------------------------------------------------


def test_ack_addressed_to_each_sender(sitl, vehicle):
    a, _ = ack_for(vehicle, "long", mavlink.MAV_CMD_RUN_PREARM_CHECKS)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    other = sitl.connect(source_system=254, source_component=191)
    try:
        m0 = mark(other)
        send_command_long(other, mavlink.MAV_CMD_RUN_PREARM_CHECKS)
        a = single_ack(other, mavlink.MAV_CMD_RUN_PREARM_CHECKS, m0, source=(254, 191))
        assert a.result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        sitl.close_conn(other)


def test_target_component_zero_means_any(vehicle):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_RUN_PREARM_CHECKS, target_component=0)
    a = single_ack(vehicle, mavlink.MAV_CMD_RUN_PREARM_CHECKS, m0)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)


# --- capabilities ---------------------------------------------------------------

REQUIRED_CAPS = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
)


def _check_version(msg):
    assert msg is not None, "no AUTOPILOT_VERSION"
    missing = REQUIRED_CAPS & ~msg.capabilities
    assert not missing, f"capabilities {msg.capabilities:#x} lack {missing:#x} (MISSION_INT|MAVLINK2|COMMAND_INT required)"


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_request_message_autopilot_version(vehicle, transport):
    a, m0 = ack_for(vehicle, transport, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    _check_version(recv(vehicle, "AUTOPILOT_VERSION", 2, since=m0))


def test_request_autopilot_capabilities(vehicle):
    a, m0 = ack_for(vehicle, "long", mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    _check_version(recv(vehicle, "AUTOPILOT_VERSION", 2, since=m0))


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_run_prearm_checks(vehicle, transport):
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_RUN_PREARM_CHECKS)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)


# --- unsupported and refused ----------------------------------------------------


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("cmd", [mavlink.MAV_CMD_DO_DIGICAM_CONTROL, 31000])
def test_unknown_commands_unsupported(vehicle, transport, cmd):
    a, _ = ack_for(vehicle, transport, cmd)
    assert a.result == mavlink.MAV_RESULT_UNSUPPORTED, f"command {cmd}: {result_name(a.result)}, expected UNSUPPORTED"


def test_refused_mode_explained_by_statustext(vehicle):
    a, m0 = ack_for(vehicle, "long", mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99, settle=0.1)
    assert a.result != mavlink.MAV_RESULT_ACCEPTED, "mode 99 accepted"
    st = statustext_after(vehicle, m0, 2.0)
    assert st is not None, "no STATUSTEXT explaining why mode 99 was refused"
    assert st.text.strip(), "empty STATUSTEXT"


# --- speed ------------------------------------------------------------------


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_change_speed_sane_accepted(vehicle, transport):
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, 1.5, -1)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"DO_CHANGE_SPEED 1.5 m/s: {result_name(a.result)}"


@pytest.mark.parametrize("transport", TRANSPORTS)
# (−1 itself is MAVLink's "no change", so the negative speed here is −2.5.)
@pytest.mark.parametrize("speed", [-2.5, math.nan], ids=["negative", "nan"])
def test_change_speed_bad_refused(vehicle, transport, speed):
    a, m0 = ack_for(vehicle, transport, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, speed, -1, settle=0.1)
    assert a.result != mavlink.MAV_RESULT_ACCEPTED, f"DO_CHANGE_SPEED {speed} accepted"
    assert a.result != mavlink.MAV_RESULT_UNSUPPORTED, "DO_CHANGE_SPEED reported UNSUPPORTED: it is a supported command"
    assert statustext_after(vehicle, m0, 2.0) is not None, f"no STATUSTEXT explaining the refused speed {speed}"


# --- message intervals (the rates themselves are measured in test_streams) ----


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_set_and_get_message_interval(vehicle, transport):
    msg_id = mavlink.MAVLINK_MSG_ID_VFR_HUD
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 250000)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    a, m0 = ack_for(vehicle, transport, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    mi = recv(vehicle, "MESSAGE_INTERVAL", 2, cond=lambda m: m.message_id == msg_id, since=m0)
    assert mi is not None, "no MESSAGE_INTERVAL answering GET_MESSAGE_INTERVAL"
    assert mi.interval_us == 250000, f"interval {mi.interval_us} µs, set 250000"
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"back to default: {result_name(a.result)}"


# --- navigation-related commands: one ACK, result depends on the navigator ----


def test_return_to_launch_one_ack(vehicle):
    a, _ = ack_for(vehicle, "long", mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert a.result != mavlink.MAV_RESULT_UNSUPPORTED, "NAV_RETURN_TO_LAUNCH is a supported command"


def test_mission_start_one_ack(vehicle):
    ack_for(vehicle, "long", mavlink.MAV_CMD_MISSION_START, 0, 0)


# --- TIMESYNC ---------------------------------------------------------------


def test_timesync(vehicle):
    ts1 = 1234567890123
    m0 = mark(vehicle)
    vehicle.mav.timesync_send(0, ts1)
    t = recv(vehicle, "TIMESYNC", 2, cond=lambda m: m.tc1 != 0, since=m0)
    assert t is not None, "no TIMESYNC answer (tc1 ≠ 0)"
    assert t.ts1 == ts1, f"TIMESYNC answer ts1 {t.ts1}, expected {ts1}"


# --- home ---------------------------------------------------------------------


def get_home(conn, transport="long"):
    a, m0 = ack_for(conn, transport, mavlink.MAV_CMD_GET_HOME_POSITION, settle=0.3)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"GET_HOME_POSITION: {result_name(a.result)}"
    h = recv(conn, "HOME_POSITION", 2, since=m0)
    assert h is not None, "no HOME_POSITION after GET_HOME_POSITION"
    return h


def test_home_is_start_position(vehicle):
    h = get_home(vehicle)
    assert close(h.latitude, HOME[0] * 1e7, 100) and close(h.longitude, HOME[1] * 1e7, 100), (
        f"home {h.latitude / 1e7}, {h.longitude / 1e7}; started at {HOME[0]}, {HOME[1]}"
    )


def test_request_message_home_position(vehicle):
    a, m0 = ack_for(vehicle, "long", mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION, settle=0.3)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, result_name(a.result)
    assert recv(vehicle, "HOME_POSITION", 2, since=m0) is not None, "no HOME_POSITION after REQUEST_MESSAGE"


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_set_home_to_location_then_to_current(vehicle, transport):
    lat, lon, alt = 47.401234, 8.551234, 500.0
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, alt)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"DO_SET_HOME location: {result_name(a.result)}"
    h = get_home(vehicle, transport)
    tol = 100 if transport == "long" else 2  # float32 degrees vs. exact ×1e7 integers
    assert close(h.latitude, lat * 1e7, tol) and close(h.longitude, lon * 1e7, tol), (
        f"home {h.latitude / 1e7}, {h.longitude / 1e7}; set {lat}, {lon}"
    )
    # param1 = 1: the current position (the disarmed vehicle is still where it started).
    pos = recv(vehicle, "GLOBAL_POSITION_INT", 3)
    assert pos is not None, "no GLOBAL_POSITION_INT"
    a, _ = ack_for(vehicle, transport, mavlink.MAV_CMD_DO_SET_HOME, 1)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"DO_SET_HOME current: {result_name(a.result)}"
    h = get_home(vehicle, transport)
    assert close(h.latitude, pos.lat, 100) and close(h.longitude, pos.lon, 100), (
        f"home {h.latitude / 1e7}, {h.longitude / 1e7}; vehicle at {pos.lat / 1e7}, {pos.lon / 1e7}"
    )

