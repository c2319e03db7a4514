"""Parameters over a real socket: the whole download, persistence across
reboots, restarts and SIGKILL, --wipe and --defaults.

Reading, setting and refusals are tested frame by frame on virtual time in
`tests/gcs_protocol.rs`.
"""

import time

import pytest

from conftest import (
    HOLD, MANUAL,
    make_sitl, mark, mavlink, param_read, param_set, param_value, port_accepts,
    recv, send_command_long, set_mode_cmd, single_ack, wait_heartbeat, wait_mode,
    result_name,
)

INSTANCE = 4          # the shared vehicle of the download test
PERSIST_INSTANCE = 5  # a fresh vehicle per persistence test

KNOWN = {
    "SYSID_THISMAV": "int",
    "CRUISE_SPEED": "real",
    "WP_RADIUS": "real",
    "VEL_KP": "real",
    "VEL_KI": "real",
    "VEL_KD": "real",
    "STR_KP": "real",
    "CRV_KP": "real",
    "FS_GCS_ENABLE": "int",
    "FS_GCS_TIMEOUT": "real",
    "FS_ACTION": "int",
    "FORMAT_VERSION": "int",
}


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("params"), INSTANCE)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def conn(sitl):
    return sitl.connect()


def download(conn, timeout=15.0):
    """PARAM_REQUEST_LIST, then re-request missing indices by index.
    Returns (first pass messages, {index: PARAM_VALUE} after re-requests, count)."""
    conn.mav.param_request_list_send(conn.target_system, 1)
    first = []
    count = None
    deadline = time.monotonic() + timeout
    last_new = time.monotonic()
    while time.monotonic() < deadline:
        m = recv(conn, "PARAM_VALUE", 0.3)
        if m is not None:
            first.append(m)
            count = m.param_count
            last_new = time.monotonic()
            if len({x.param_index for x in first}) >= count:
                break
        elif first and time.monotonic() - last_new > 1.0:
            break
    assert first, "no PARAM_VALUE after PARAM_REQUEST_LIST"
    got = {m.param_index: m for m in first}
    for idx in [i for i in range(count) if i not in got]:
        pv = param_read(conn, index=idx, timeout=2)
        assert pv is not None, f"parameter index {idx} missing and PARAM_REQUEST_READ by index got no answer"
        got[idx] = pv
    return first, got, count


@pytest.fixture(scope="module")
def table(conn):
    return download(conn)


def test_download_all(table):
    first, got, count = table
    assert count > len(KNOWN) - 1, f"param_count {count}"
    counts = {m.param_count for m in first}
    assert counts == {count}, f"param_count not constant: {sorted(counts)}"
    indices = [m.param_index for m in first]
    dup = sorted({i for i in indices if indices.count(i) > 1})
    assert not dup, f"indices sent more than once in one PARAM_REQUEST_LIST: {dup}"
    assert all(0 <= i < count for i in indices), f"index out of 0..{count - 1}: {sorted(set(indices))}"
    assert sorted(got) == list(range(count))
    names = [m.param_id for m in got.values()]
    assert len(set(names)) == count, "duplicate parameter names"
    missing = sorted(set(KNOWN) - set(names))
    assert not missing, f"parameters missing: {missing}"


# --- persistence (a fresh vehicle and state directory per test) -------------


@pytest.fixture
def fresh(sitl_factory):
    return sitl_factory(PERSIST_INSTANCE)


def _set_cruise(conn, value):
    pv = param_set(conn, "CRUISE_SPEED", value)
    assert pv is not None and pv.param_value == pytest.approx(value), f"setting CRUISE_SPEED {value}: {pv}"


def _cruise(sitl):
    c = sitl.connect()
    try:
        assert wait_heartbeat(c, 5) is not None
        return param_value(c, "CRUISE_SPEED")
    finally:
        sitl.close_conn(c)


def _sim_time(conn, timeout=3.0):
    m = recv(conn, "SYSTEM_TIME", timeout)
    assert m is not None, "no SYSTEM_TIME"
    return m.time_boot_ms


def test_persists_across_reboot_command(fresh):
    fresh.start(wipe=True)
    c = fresh.connect()
    _set_cruise(c, 1.5)
    assert set_mode_cmd(c, HOLD).result == mavlink.MAV_RESULT_ACCEPTED
    assert wait_mode(c, HOLD) is not None
    # Let the boot clock pass 4 s so a restart is visible as a smaller time_boot_ms.
    deadline = time.monotonic() + 6
    while _sim_time(c) < 4000 and time.monotonic() < deadline:
        pass
    before_ms = _sim_time(c)
    m0 = mark(c)
    send_command_long(c, mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
    ack = single_ack(c, mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, m0, settle=0.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"reboot: {result_name(ack.result)}"
    # Heartbeats resume within 10 s, on this link or after reconnecting.
    deadline = time.monotonic() + 10
    hb = None
    while hb is None and time.monotonic() < deadline:
        try:
            hb = recv(c, "HEARTBEAT", 1.0, cond=lambda h: h.custom_mode == MANUAL)
        except OSError:
            hb = None
        if hb is None and port_accepts(fresh.tcp_port):
            fresh.close_conn(c)
            try:
                c = fresh.connect()
            except OSError:
                pass
    assert hb is not None, "no HEARTBEAT in MANUAL (the initial mode) within 10 s of the reboot command"
    assert fresh.alive(), "the process exited instead of restarting"
    after_ms = _sim_time(c)
    assert after_ms < before_ms, f"time_boot_ms {after_ms} after the reboot, {before_ms} before: no restart"
    assert param_value(c, "CRUISE_SPEED") == pytest.approx(1.5), "CRUISE_SPEED not kept across the reboot"


def test_persists_across_process_restart(fresh):
    fresh.start(wipe=True)
    c = fresh.connect()
    _set_cruise(c, 1.5)
    rc = fresh.stop()
    assert rc is not None
    fresh.start()
    assert _cruise(fresh) == pytest.approx(1.5), "CRUISE_SPEED lost after SIGTERM and restart"


def test_persists_across_sigkill(fresh):
    """A set parameter is on disk at once, as on a vehicle that may lose power."""
    fresh.start(wipe=True)
    c = fresh.connect()
    _set_cruise(c, 1.5)
    time.sleep(0.5)
    fresh.kill()
    fresh.start()
    assert _cruise(fresh) == pytest.approx(1.5), "CRUISE_SPEED lost after SIGKILL and restart"


def test_wipe_restores_defaults(fresh):
    fresh.start(wipe=True)
    c = fresh.connect()
    _set_cruise(c, 1.5)
    fresh.restart(wipe=True)
    assert _cruise(fresh) == pytest.approx(2.0), "--wipe did not restore the default CRUISE_SPEED"


def test_defaults_file(sitl_factory, tmp_path):
    defaults = tmp_path / "rover.parm"
    defaults.write_text("# test defaults\nCRUISE_SPEED 3.0\n")
    s = sitl_factory(PERSIST_INSTANCE, defaults=defaults, state_dir=tmp_path / "fresh-state")
    s.start()
    assert _cruise(s) == pytest.approx(3.0), "--defaults CRUISE_SPEED 3.0 not applied on a fresh state dir"
    # A value set over MAVLink is stored and wins over the defaults file on the next start.
    c = s.connect()
    _set_cruise(c, 1.5)
    time.sleep(0.5)  # what is tested here is precedence, not saving under SIGTERM (test above)
    s.restart()
    assert _cruise(s) == pytest.approx(1.5), "stored CRUISE_SPEED lost to the --defaults file on restart"
