"""The `trikepilot signing` subcommand installs a MAVLink 2 signing key
offline, and a SITL started on that state directory enforces it (a real
process and a real file). The signing protocol itself (SETUP_SIGNING,
unsigned / wrongly signed / replayed messages, signed output, trusted
links, the key across a restart, disabling, refusal while armed,
SYSID_ENFORCE) is tested on virtual time in `tests/signing_protocol.rs`."""

import hashlib
import subprocess

from conftest import BIN, param_set

INSTANCE = 30
KEY = hashlib.sha256(b"trikepilot test passphrase").digest()


def signed(c, key):
    c.setup_signing(key, sign_outgoing=True)
    return c


def cruise_set(c, value):
    pv = param_set(c, "CRUISE_SPEED", value, timeout=1.5)
    return pv is not None and abs(pv.param_value - value) < 1e-4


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
