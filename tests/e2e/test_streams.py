"""Telemetry over a real process: the default streams on TCP and on UDP
(one smoke test per transport), and `--speedup`. Which streams flow, what
they say, and rate control are tested on virtual time in
`tests/streams_protocol.rs`."""

import pytest

from conftest import collect, listen_udp, make_sitl, mavlink, recv, udp_port_free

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


# --- what flows without asking ------------------------------------------------


def test_default_telemetry_on_tcp(conn):
    seen, _ = default_types_seen(conn)
    missing = [t for t in DEFAULT_TYPES if t not in seen]
    assert not missing, f"not flowing by default on TCP: {missing} (seen {sorted(seen)})"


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
