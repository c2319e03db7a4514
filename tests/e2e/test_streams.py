"""Telemetry over a real process: the default streams on TCP and on UDP
(one smoke test per transport), and `--speedup`. Which streams flow, what
they say, and rate control are tested on virtual time in
`tests/streams_protocol.rs`."""

import pytest

import time

from conftest import collect, listen_udp, make_sitl, mavlink, param_set, pump, recv, udp_port_free

INSTANCE = 6
SPEEDUP_INSTANCE = 7
SIMTIME_INSTANCES = {10: 70, 100: 71}
MAX_CLIENT_INSTANCE = 72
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


# --- streams keep simulated time at every speed-up ------------------------------


def _in_span(msgs, first, last):
    """The messages received from `first` to `last` (indices), inclusive."""
    return msgs[first:last + 1]


@pytest.mark.parametrize("speedup", [10, 100])
def test_streams_keep_simulated_time(tmp_path, speedup):
    """Counted against the messages' own time_boot_ms, a pymavlink client
    gets every stream and every heartbeat at their simulated rates, within
    one message (the table of the issue: at 10× 32 heartbeats in 49 s and
    at 100× 47 in 484 s, before the per-link budget)."""
    s = make_sitl(tmp_path, SIMTIME_INSTANCES[speedup], speedup=speedup)
    s.start(wipe=True)
    try:
        c = s.connect()
        assert recv(c, "ATTITUDE", 5) is not None, "no ATTITUDE"
        msgs = collect(c, None, 5.0)
        idx = [i for i, m in enumerate(msgs) if m.get_type() == "ATTITUDE"]
        assert len(idx) >= 2, "no ATTITUDE stream"
        first, last = idx[0], idx[-1]
        t0, t1 = msgs[first].time_boot_ms, msgs[last].time_boot_ms
        span = (t1 - t0) / 1000.0
        assert span >= 5.0 * speedup * 0.5, f"{span} s of simulated time in 5 s at {speedup}×"
        inside = _in_span(msgs, first, last)

        def stamped(kind):
            return [m for m in inside if m.get_type() == kind and t0 <= m.time_boot_ms <= t1]

        counts = {
            "HEARTBEAT (1 Hz)": (sum(1 for m in inside if m.get_type() == "HEARTBEAT"), span * 1.0),
            "ATTITUDE (4 Hz)": (len(stamped("ATTITUDE")), span * 4.0 + 1),
            "GLOBAL_POSITION_INT (4 Hz)": (len(stamped("GLOBAL_POSITION_INT")), span * 4.0 + 1),
            "SYSTEM_TIME (1 Hz)": (len([m for m in inside if m.get_type() == "SYSTEM_TIME"]), span * 1.0),
        }
        for what, (n, expected) in counts.items():
            # Within one message of simulated time × rate (one more for a
            # message at either end of the span).
            assert abs(n - expected) <= 1.5, f"{speedup}×: {what} {n} in {span:.1f} s, expected {expected:.1f}"
        assert not any(
            m.get_type() == "STATUSTEXT" and "thinned" in m.text for m in msgs
        ), f"{speedup}×: thinned below the budget"
    finally:
        s.stop()


def test_a_quiet_client_at_max_sees_time_advance_and_gets_answers(tmp_path):
    """At MAX the link's budget thins the streams (the heartbeat last) and
    says so once; a client that never asks for rates still sees simulated
    time advance and gets its PARAM_SET echo within a second."""
    s = make_sitl(tmp_path, MAX_CLIENT_INSTANCE, speedup="MAX")
    s.start(wipe=True)
    try:
        c = s.connect()
        pump(c, 2.0)
        stamps = [m.time_boot_ms for m in c.history if m.get_type() == "SYSTEM_TIME"]
        assert len(stamps) >= 2 and stamps[-1] > stamps[0], f"time_boot_ms not advancing: {stamps[:5]}"
        texts = [m.text for m in c.history if m.get_type() == "STATUSTEXT" and "thinned" in m.text]
        assert len(texts) == 1, f"thinning announced once: {texts}"
        for i in range(3):
            t = time.monotonic()
            pv = param_set(c, "CRUISE_SPEED", 1.5 + 0.1 * i, timeout=3.0)
            assert pv is not None, "no PARAM_SET echo at MAX"
            assert time.monotonic() - t < 1.0, f"PARAM_SET echo after {time.monotonic() - t:.2f} s at MAX"
    finally:
        s.stop()
