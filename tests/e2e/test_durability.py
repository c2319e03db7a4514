"""A confirmation is a promise: the PARAM_VALUE echo and the MISSION_ACK go
out only once the change is on disk, so a SIGKILL (or a power cut) the
moment the ground station hears them loses nothing; and a state directory
that cannot be written is reported to the ground station (STATUSTEXT,
MISSION_ACK ERROR, SYS_STATUS) and refuses arming, instead of confirming
changes that a restart would lose.
"""

import os
import subprocess
import time

import pytest

from conftest import (
    mark, mavlink, param_set, param_value, recv, statustext_after, command_long,
)
from test_mission import download, same_items, upload, waypoint

PARAM_INSTANCE = 44
MISSION_INSTANCE = 45
DISK_INSTANCE = 46
LOGGING = mavlink.MAV_SYS_STATUS_LOGGING


def test_a_param_echo_survives_a_sigkill_right_after_it(sitl_factory):
    s = sitl_factory(PARAM_INSTANCE)
    s.start(wipe=True)
    for k in range(6):
        c = s.connect()
        if k:
            assert param_value(c, "CRUISE_SPEED") == pytest.approx(1.0 + 0.1 * (k - 1), abs=1e-5), \
                f"round {k}: the confirmed value was lost"
        echo = param_set(c, "CRUISE_SPEED", 1.0 + 0.1 * k)
        assert echo is not None
        s.kill()  # the moment the echo is in
        s.start()
    s.stop()


def test_a_mission_ack_survives_a_sigkill_right_after_it(sitl_factory):
    s = sitl_factory(MISSION_INSTANCE)
    s.start(wipe=True)
    for k in range(3):
        c = s.connect()
        n = 200 + k
        items = [waypoint(0, 22.319, 87.3091)] + [waypoint(i, 22.319 + i * 1e-5, 87.3091) for i in range(1, n)]
        ack, _ = upload(c, items)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
        s.kill()  # the moment the ACK is in
        s.start()
        c = s.connect()
        same_items(download(c), items)
    s.stop()


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB tmpfs as the state dir (needs root and mount, as in CI)."""
    d = tmp_path / "small"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", "-l", str(d)], capture_output=True)


def fill(path):
    """Fill the file system of `path` up; returns the filler file."""
    filler = path / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        while os.write(fd, b"\0" * 4096) > 0:
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    return filler


def test_a_full_disk_is_reported_and_refuses_arming(sitl_factory, small_disk, tmp_path):
    # No loop log: only the state files compete for the space.
    defaults = tmp_path / "no-log.parm"
    defaults.write_text("LOG_LOOP 0\n")
    s = sitl_factory(DISK_INSTANCE, state_dir=small_disk, defaults=defaults)
    s.start(wipe=True)
    c = s.connect()
    filler = fill(small_disk)
    m0 = mark(c)
    echo = param_set(c, "CRUISE_SPEED", 1.7)
    assert echo is not None and echo.param_value == pytest.approx(1.7), echo
    txt = statustext_after(c, m0, timeout=3, cond=lambda m: "Cannot save params.parm" in m.text)
    assert txt is not None, "no STATUSTEXT about the failed save"
    assert txt.severity <= mavlink.MAV_SEVERITY_CRITICAL
    items = [waypoint(0, 22.319, 87.3091)] + [waypoint(i, 22.319 + i * 1e-5, 87.3091) for i in range(1, 30)]
    ack, _ = upload(c, items)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ERROR, ack
    st = recv(c, "SYS_STATUS", 3, since=m0, cond=lambda m: m.onboard_control_sensors_present & LOGGING)
    assert st is not None and not st.onboard_control_sensors_health & LOGGING, st
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result != mavlink.MAV_RESULT_ACCEPTED, ack
    # Space again: the next change is saved and the vehicle may arm.
    os.remove(filler)
    m1 = mark(c)
    assert param_set(c, "CRUISE_SPEED", 1.8) is not None
    assert statustext_after(c, m1, timeout=3, cond=lambda m: "saved again" in m.text) is not None
    # The mission that could not be saved is tried again within 5 s.
    st = recv(c, "SYS_STATUS", 10, since=m1, cond=lambda m: m.onboard_control_sensors_health & LOGGING)
    assert st is not None, "the state store never became healthy again"
    s.stop()
    s.start()
    c = s.connect()
    assert param_value(c, "CRUISE_SPEED") == pytest.approx(1.8, abs=1e-5)
    same_items(download(c), items)
    s.stop()
