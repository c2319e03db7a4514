"""Several links: two TCP clients, two instances side by side, other systems' messages."""

import pytest

from conftest import (
    HOLD, MANUAL, collect, ensure_manual_disarmed, listen_udp, make_sitl, mark,
    mavlink, param_read, param_set, param_value, port_accepts, recv, send_command_long,
    single_ack, tcp_port, udp_port, udp_port_free, wait_heartbeat, wait_mode,
)

INSTANCE_A = 8
INSTANCE_B = 9


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("links"), INSTANCE_A)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture
def two(sitl):
    a = sitl.connect(source_component=190)
    b = sitl.connect(source_component=191)
    assert wait_heartbeat(a, 3) is not None and wait_heartbeat(b, 3) is not None, "a client got no HEARTBEAT"
    ensure_manual_disarmed(a)
    yield a, b
    ensure_manual_disarmed(a)
    sitl.close_conn(a)
    sitl.close_conn(b)


# --- two TCP clients -------------------------------------------------------------


def test_both_clients_get_heartbeats(two):
    a, b = two
    for name, c in (("A", a), ("B", b)):
        hbs = collect(c, "HEARTBEAT", 2.2)
        assert len(hbs) >= 2, f"client {name}: {len(hbs)} HEARTBEATs in 2.2 s"


def test_param_set_seen_by_other_client(two):
    a, b = two
    try:
        mb = mark(b)
        pv = param_set(a, "WP_RADIUS", 3.5)
        assert pv is not None and pv.param_value == pytest.approx(3.5), "client A's PARAM_SET not answered"
        seen = recv(b, "PARAM_VALUE", 2, cond=lambda m: m.param_id == "WP_RADIUS", since=mb)
        assert seen is not None, "client B saw no PARAM_VALUE after client A's PARAM_SET"
        assert seen.param_value == pytest.approx(3.5)

        ma = mark(a)
        pv = param_set(b, "WP_RADIUS", 4.5)
        assert pv is not None and pv.param_value == pytest.approx(4.5), "client B's PARAM_SET not answered"
        seen = recv(a, "PARAM_VALUE", 2, cond=lambda m: m.param_id == "WP_RADIUS", since=ma)
        assert seen is not None and seen.param_value == pytest.approx(4.5), "client A did not see client B's change"
    finally:
        param_set(a, "WP_RADIUS", 1.0)


def test_commands_from_both_clients(two):
    a, b = two
    # A changes the mode; B sees it; each gets its own ACK.
    ma, mb = mark(a), mark(b)
    send_command_long(a, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD)
    ack = single_ack(a, mavlink.MAV_CMD_DO_SET_MODE, ma, settle=0.3)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert wait_mode(b, HOLD, 3, since=mb) is not None, "client B never saw the HOLD set by client A"
    mb = mark(b)
    send_command_long(b, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL)
    ack = single_ack(b, mavlink.MAV_CMD_DO_SET_MODE, mb, settle=0.3, source=(255, 191))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert wait_mode(a, MANUAL, 3) is not None, "client A never saw the MANUAL set by client B"


def test_client_leaving_does_not_disturb_others(sitl, two):
    a, b = two
    sitl.close_conn(b)
    hbs = collect(a, "HEARTBEAT", 2.2)
    assert len(hbs) >= 2, f"remaining client: {len(hbs)} HEARTBEATs in 2.2 s after the other disconnected"
    c = sitl.connect(source_component=192)
    try:
        assert wait_heartbeat(c, 3) is not None, "a client connecting later got no HEARTBEAT"
        pv = param_read(c, "CRUISE_SPEED")
        assert pv is not None, "a client connecting later cannot read parameters"
    finally:
        sitl.close_conn(c)


# --- messages for another system ----------------------------------------------


def test_param_set_for_other_system_ignored(sitl):
    c = sitl.connect()
    try:
        before = param_value(c, "CRUISE_SPEED")
        m0 = mark(c)
        c.mav.param_set_send(99, 1, b"CRUISE_SPEED", 5.0, mavlink.MAV_PARAM_TYPE_REAL32)
        msgs = collect(c, "PARAM_VALUE", 1.5, since=m0)
        assert not [m for m in msgs if m.param_id == "CRUISE_SPEED"], "answered a PARAM_SET addressed to system 99"
        assert param_value(c, "CRUISE_SPEED") == before, "a PARAM_SET addressed to system 99 changed CRUISE_SPEED"
    finally:
        sitl.close_conn(c)


def test_command_for_other_system_ignored(sitl):
    c = sitl.connect()
    try:
        ensure_manual_disarmed(c)
        m0 = mark(c)
        send_command_long(c, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD, target_system=99)
        send_command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target_system=99)
        msgs = collect(c, ["COMMAND_ACK", "HEARTBEAT"], 1.5, since=m0)
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        assert not acks, f"COMMAND_ACK for commands addressed to system 99: {acks}"
        hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        assert hbs and all(h.custom_mode == MANUAL and not h.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for h in hbs), (
            "commands addressed to system 99 changed the vehicle"
        )
    finally:
        sitl.close_conn(c)


# --- instances side by side -------------------------------------------------------


def _side_by_side(tmp_path, ia, ib):
    a = make_sitl(tmp_path, ia)
    b = make_sitl(tmp_path, ib)
    try:
        a.start(wipe=True)
        b.start(wipe=True)
        ca, cb = a.connect(), b.connect()
        ha, hb = wait_heartbeat(ca, 3), wait_heartbeat(cb, 3)
        assert ha is not None and ha.get_srcSystem() == ia + 1, f"instance {ia} on TCP {tcp_port(ia)}: system id {ha and ha.get_srcSystem()}"
        assert hb is not None and hb.get_srcSystem() == ib + 1, f"instance {ib} on TCP {tcp_port(ib)}: system id {hb and hb.get_srcSystem()}"
        # Independent parameters.
        pv = param_set(ca, "CRUISE_SPEED", 1.25)
        assert pv is not None and pv.param_value == pytest.approx(1.25)
        assert param_value(cb, "CRUISE_SPEED") == pytest.approx(2.0), f"instance {ib} changed with instance {ia}"
        assert param_value(ca, "CRUISE_SPEED") == pytest.approx(1.25)
        # Each sends UDP to its own port.
        for s in (a, b):
            if not udp_port_free(s.udp_port):
                continue
            u = listen_udp(s.udp_port, target_system=0)
            try:
                m = recv(u, "HEARTBEAT", 3)
                assert m is not None, f"no HEARTBEAT on UDP {s.udp_port}"
                assert m.get_srcSystem() == s.sysid, f"UDP {s.udp_port} carries system {m.get_srcSystem()}, expected {s.sysid}"
            finally:
                u.close()
    finally:
        a.stop()
        b.stop()


def test_two_instances_side_by_side(tmp_path):
    _side_by_side(tmp_path, INSTANCE_B, INSTANCE_B + 1)


def test_instances_0_and_1(tmp_path):
    """The documented defaults: instance 0 on TCP 5760 (system 1), instance 1 on 5770 (system 2)."""
    busy = [p for p in (tcp_port(0), tcp_port(1)) if port_accepts(p)]
    busy += [p for p in (udp_port(0), udp_port(1)) if not udp_port_free(p)]
    if busy:
        pytest.skip(f"ports {busy} in use (a developer's SITL or ground station?)")
    _side_by_side(tmp_path, 0, 1)

