"""MAVLink 2 message signing with pymavlink's signing support: SETUP_SIGNING
installs the key, unsigned / wrongly signed / replayed messages are dropped,
our messages are signed, the key persists, a trusted link is exempt, and the
`trikepilot signing` subcommand installs a key offline."""

import hashlib
import socket
import subprocess
import time

import pytest

from conftest import (
    BIN, GCS_COMPID, GCS_SYSID, connect, mark, mavlink, param_set, pump, recv, statustext_after,
)

INSTANCE = 30
KEY = hashlib.sha256(b"trikepilot test passphrase").digest()
WRONG = hashlib.sha256(b"not the key").digest()


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def signed(c, key):
    c.setup_signing(key, sign_outgoing=True)
    return c


def setup_signing(c, key):
    m0 = mark(c)
    c.mav.setup_signing_send(c.target_system, 1, key, int((time.time() - 1420070400) * 1e5))
    return statustext_after(c, m0, 3.0, cond=lambda m: "Signing" in m.text)


def cruise_set(c, value):
    pv = param_set(c, "CRUISE_SPEED", value, timeout=1.5)
    return pv is not None and abs(pv.param_value - value) < 1e-4


def test_signing_end_to_end(sitl_factory):
    trusted_port = free_port()
    s = sitl_factory(INSTANCE, extra=["--link", f"tcpin:127.0.0.1:{trusted_port},trusted"])
    s.start(wipe=True)
    c = s.connect()
    assert cruise_set(c, 1.1), "unsigned PARAM_SET refused before signing is on"
    t = setup_signing(c, KEY)
    assert t is not None and "Signing enabled" in t.text, t
    # Unsigned: ignored.
    assert not cruise_set(c, 1.2), "unsigned PARAM_SET accepted with signing on"
    # Wrong key: ignored.
    w = signed(s.connect(source_system=GCS_SYSID, source_component=191), WRONG)
    assert not cruise_set(w, 1.3), "PARAM_SET with the wrong key accepted"
    # Right key: accepted, and the vehicle's messages are signed.
    g = signed(s.connect(source_system=GCS_SYSID, source_component=192), KEY)
    assert cruise_set(g, 1.4), "correctly signed PARAM_SET not accepted"
    hb = recv(g, "HEARTBEAT", 3.0)
    assert hb is not None and getattr(hb, "_signed", False), "vehicle heartbeat not signed"
    # Replay: the same signed bytes again are dropped.
    msg = g.mav.param_set_encode(g.target_system, 1, b"CRUISE_SPEED", 1.6, mavlink.MAV_PARAM_TYPE_REAL32)
    old = msg.pack(g.mav)
    g.write(old)
    assert recv(g, "PARAM_VALUE", 2.0, cond=lambda m: abs(m.param_value - 1.6) < 1e-4) is not None
    assert cruise_set(g, 1.7)
    m_replay = mark(g)
    g.write(old)  # replayed
    pump(g, 0.5)
    assert not any(
        m.get_type() == "PARAM_VALUE" and abs(m.param_value - 1.6) < 1e-4
        for m in g.history[m_replay:]
    ), "replayed PARAM_SET was applied"
    assert cruise_set(g, 1.7)
    # A trusted link takes unsigned messages.
    tr = connect(trusted_port, source_component=193, target_system=s.sysid)
    try:
        assert cruise_set(tr, 1.8), "trusted link refused an unsigned PARAM_SET"
    finally:
        tr.close()
    # The key persists across a restart.
    s.restart()
    c2 = s.connect()
    assert not cruise_set(c2, 1.9), "signing off after restart"
    g2 = signed(s.connect(source_component=194), KEY)
    assert cruise_set(g2, 2.1)
    # Disabling: an all-zero key, sent signed (the answer comes unsigned).
    g2.mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
    t = setup_signing(g2, bytes(32))
    assert t is not None and "Signing disabled" in t.text
    c3 = s.connect(source_component=195)
    assert cruise_set(c3, 2.2), "unsigned refused after disabling signing"
    s.stop()


def test_setup_signing_refused_while_armed(sitl_factory):
    s = sitl_factory(INSTANCE)
    s.start(wipe=True)
    c = s.connect()
    m0 = mark(c)
    c.mav.command_long_send(c.target_system, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = recv(c, "COMMAND_ACK", 3.0, since=m0, cond=lambda a: a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    t = setup_signing(c, KEY)
    assert t is not None and "refused" in t.text, t
    assert cruise_set(c, 1.3), "signing was turned on while armed"
    s.stop()


def test_signing_subcommand_installs_a_key_offline(sitl_factory, tmp_path):
    state = tmp_path / "offline-state"
    out = subprocess.run([str(BIN), "signing", "generate", "--state-dir", str(state), "--passphrase",
                          "trikepilot test passphrase"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert KEY.hex() in out.stdout
    again = subprocess.run([str(BIN), "signing", "generate", "--state-dir", str(state)], capture_output=True, text=True, timeout=30)
    assert again.returncode != 0 and "already" in again.stderr
    key_file = state / "signing.key"
    assert (key_file.stat().st_mode & 0o077) == 0, "key file readable by others"
    s = sitl_factory(INSTANCE, state_dir=state)
    s.start(wipe=True)
    assert not cruise_set(s.connect(), 1.2), "unsigned accepted with an installed key"
    assert cruise_set(signed(s.connect(source_component=196), KEY), 1.3)
    s.stop()


def test_sysid_enforce_only_obeys_the_configured_gcs(sitl_factory):
    s = sitl_factory(INSTANCE)
    s.start(wipe=True)
    c = s.connect()  # system 255 = SYSID_MYGCS
    assert param_set(c, "SYSID_ENFORCE", 1) is not None
    stranger = s.connect(source_system=77, source_component=190)
    assert not cruise_set(stranger, 1.2), "a stranger's PARAM_SET was obeyed"
    m0 = mark(stranger)
    stranger.mav.command_long_send(stranger.target_system, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
    assert recv(stranger, "COMMAND_ACK", 1.5, since=m0) is None, "a stranger's command was answered"
    hb = recv(c, "HEARTBEAT", 2.0)
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "a stranger armed the vehicle"
    # Reading stays open to anyone.
    m1 = mark(stranger)
    stranger.mav.param_request_read_send(stranger.target_system, 1, b"CRUISE_SPEED", -1)
    assert recv(stranger, "PARAM_VALUE", 2.0, since=m1) is not None
    assert cruise_set(c, 1.4), "the configured GCS was refused"
    s.stop()
