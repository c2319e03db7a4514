"""Telemetry: what flows by default on TCP and UDP, and rate control."""

import math

import pytest

from conftest import (
    close, collect, listen_udp, make_sitl, mark, mavlink, pump, recv, result_name,
    send_command_long, single_ack, udp_port_free,
)

INSTANCE = 6
SPEEDUP_INSTANCE = 7
HOME = (-35.363262, 149.165237, 584.0, 90.0)

DEFAULT_TYPES = [
    "HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "VFR_HUD",
    "SERVO_OUTPUT_RAW", "WHEEL_DISTANCE", "SYSTEM_TIME", "BATTERY_STATUS", "HOME_POSITION",
]


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("streams"), INSTANCE, home=HOME)
    assert udp_port_free(s.udp_port), f"UDP port {s.udp_port} is taken; the UDP test needs it"
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def conn(sitl):
    return sitl.connect()


def default_types_seen(conn, window=3.0, home_wait=6.0):
    msgs = collect(conn, None, window)
    seen = {m.get_type() for m in msgs}
    if "HOME_POSITION" not in seen:  # may be slow
        if recv(conn, "HOME_POSITION", home_wait) is not None:
            seen.add("HOME_POSITION")
    return seen, msgs


def sim_rate(msgs):
    """Messages per second of simulated time, from their time_boot_ms stamps."""
    if len(msgs) < 2:
        return 0.0
    span = (msgs[-1].time_boot_ms - msgs[0].time_boot_ms) / 1000.0
    assert span > 0, f"time_boot_ms not advancing: {[m.time_boot_ms for m in msgs]}"
    return (len(msgs) - 1) / span


def set_interval(conn, msg_id, interval_us):
    m0 = mark(conn)
    send_command_long(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
    a = single_ack(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, m0, settle=0.2)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"SET_MESSAGE_INTERVAL {msg_id} {interval_us}: {result_name(a.result)}"


def get_interval(conn, msg_id):
    m0 = mark(conn)
    send_command_long(conn, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
    a = single_ack(conn, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, m0, settle=0.2)
    assert a.result == mavlink.MAV_RESULT_ACCEPTED, f"GET_MESSAGE_INTERVAL {msg_id}: {result_name(a.result)}"
    mi = recv(conn, "MESSAGE_INTERVAL", 2, cond=lambda m: m.message_id == msg_id, since=m0)
    assert mi is not None, f"no MESSAGE_INTERVAL for {msg_id}"
    return mi.interval_us


# --- what flows without asking ------------------------------------------------


@pytest.fixture(scope="module")
def tcp_default(conn):
    return default_types_seen(conn)


def test_default_telemetry_on_tcp(tcp_default):
    seen, _ = tcp_default
    missing = [t for t in DEFAULT_TYPES if t not in seen]
    assert not missing, f"not flowing by default on TCP: {missing} (seen {sorted(seen)})"


def test_pid_tuning_not_sent_by_default(tcp_default):
    seen, _ = tcp_default
    assert "PID_TUNING" not in seen, "PID_TUNING sent without being enabled"


def test_default_telemetry_on_udp(sitl):
    udp = listen_udp(sitl.udp_port, target_system=sitl.sysid)
    try:
        seen, msgs = default_types_seen(udp)
        missing = [t for t in DEFAULT_TYPES if t not in seen]
        assert not missing, f"not flowing by default on UDP {sitl.udp_port}: {missing} (seen {sorted(seen)})"
        hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
        assert hb.get_srcSystem() == sitl.sysid and hb.type == mavlink.MAV_TYPE_GROUND_ROVER
    finally:
        udp.close()


def test_sys_status_sensors(tcp_default):
    _, msgs = tcp_default
    s = next(m for m in msgs if m.get_type() == "SYS_STATUS")
    assert s.onboard_control_sensors_present, "no sensors present"
    assert s.onboard_control_sensors_enabled, "no sensors enabled"
    assert s.onboard_control_sensors_health, "no sensors healthy"


def test_wheel_distance(tcp_default):
    _, msgs = tcp_default
    w = next(m for m in msgs if m.get_type() == "WHEEL_DISTANCE")
    assert w.count >= 1, f"WHEEL_DISTANCE count {w.count}"


def test_position_is_home_while_disarmed(conn):
    pos = collect(conn, "GLOBAL_POSITION_INT", 1.5)
    assert pos, "no GLOBAL_POSITION_INT"
    for p in pos:
        assert close(p.lat, HOME[0] * 1e7, 100) and close(p.lon, HOME[1] * 1e7, 100), (
            f"position {p.lat / 1e7}, {p.lon / 1e7}; --home {HOME[0]}, {HOME[1]}"
        )
    h = recv(conn, "HOME_POSITION", 8)
    assert h is not None, "no HOME_POSITION"
    assert close(h.latitude, HOME[0] * 1e7, 100) and close(h.longitude, HOME[1] * 1e7, 100), (
        f"HOME_POSITION {h.latitude / 1e7}, {h.longitude / 1e7}; --home {HOME[0]}, {HOME[1]}"
    )


def test_heading_from_home_argument(conn):
    """--home's fourth number is the initial heading (90°: east)."""
    hud = recv(conn, "VFR_HUD", 3)
    att = recv(conn, "ATTITUDE", 3)
    assert hud is not None and att is not None
    assert abs(hud.heading - 90) <= 2, f"VFR_HUD heading {hud.heading}, --home heading 90"
    assert abs(att.yaw - math.pi / 2) < 0.05, f"ATTITUDE yaw {att.yaw:.3f} rad, expected {math.pi / 2:.3f}"


# --- SET_MESSAGE_INTERVAL -------------------------------------------------------


def test_message_interval_attitude(conn):
    att = mavlink.MAVLINK_MSG_ID_ATTITUDE
    try:
        set_interval(conn, att, 100000)
        pump(conn, 0.4)
        r = sim_rate(collect(conn, "ATTITUDE", 3.0))
        assert 7.0 <= r <= 13.0, f"ATTITUDE at {r:.2f} Hz (sim time) after asking for 10 Hz"
        assert get_interval(conn, att) == 100000

        set_interval(conn, att, 500000)
        pump(conn, 0.6)
        r = sim_rate(collect(conn, "ATTITUDE", 3.0))
        assert 1.4 <= r <= 2.6, f"ATTITUDE at {r:.2f} Hz (sim time) after asking for 2 Hz"
        assert get_interval(conn, att) == 500000

        set_interval(conn, att, -1)
        pump(conn, 0.6)
        n = len(collect(conn, "ATTITUDE", 3.0))
        assert n == 0, f"{n} ATTITUDE messages in 3 s after disabling it"
        assert get_interval(conn, att) == -1
    finally:
        set_interval(conn, att, 0)
    assert recv(conn, "ATTITUDE", 3) is not None, "ATTITUDE not back after SET_MESSAGE_INTERVAL 0 (default)"
    assert get_interval(conn, att) > 0, "default ATTITUDE interval should be reported as > 0 µs"


def test_pid_tuning_on_request(conn):
    pid = mavlink.MAVLINK_MSG_ID_PID_TUNING
    set_interval(conn, pid, 100000)
    try:
        m = recv(conn, "PID_TUNING", 2.0)
        assert m is not None, "no PID_TUNING within 2 s of enabling it at 10 Hz"
    finally:
        set_interval(conn, pid, -1)
    pump(conn, 0.4)
    n = len(collect(conn, "PID_TUNING", 1.5))
    assert n == 0, f"{n} PID_TUNING after disabling it again"


def test_request_data_stream_position(conn):
    def rate():
        return sim_rate(collect(conn, "GLOBAL_POSITION_INT", 2.5))

    sysid = conn.target_system
    conn.mav.request_data_stream_send(sysid, 1, mavlink.MAV_DATA_STREAM_POSITION, 2, 1)
    pump(conn, 0.6)
    low = rate()
    conn.mav.request_data_stream_send(sysid, 1, mavlink.MAV_DATA_STREAM_POSITION, 10, 1)
    pump(conn, 0.6)
    high = rate()
    assert high >= 7.0 and high > 1.5 * low, (
        f"GLOBAL_POSITION_INT at {low:.2f} Hz after REQUEST_DATA_STREAM POSITION 2 Hz, {high:.2f} Hz after 10 Hz"
    )


# --- speed-up --------------------------------------------------------------------


def test_speedup_runs_sim_time_faster(tmp_path):
    s = make_sitl(tmp_path, SPEEDUP_INSTANCE, speedup=4)
    s.start(wipe=True)
    try:
        c = s.connect()
        first = recv(c, "SYSTEM_TIME", 3)
        assert first is not None, "no SYSTEM_TIME"
        t0 = first._wall
        msgs = collect(c, ["SYSTEM_TIME", "HEARTBEAT"], 3.0)
        times = [m for m in msgs if m.get_type() == "SYSTEM_TIME"]
        assert times, "no SYSTEM_TIME"
        last = times[-1]
        ratio = (last.time_boot_ms - first.time_boot_ms) / 1000.0 / (last._wall - t0)
        assert 3.0 <= ratio <= 5.0, f"sim time ran {ratio:.2f}× wall time with --speedup 4"
        hbs = sum(1 for m in msgs if m.get_type() == "HEARTBEAT")
        assert 8 <= hbs <= 17, f"{hbs} HEARTBEATs in 3 s wall at --speedup 4 (1 Hz sim time → ≈12)"
    finally:
        s.stop()
