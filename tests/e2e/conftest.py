"""End-to-end tests: start `trikepilot sitl`, talk to it with pymavlink.

The binary is `$TRIKEPILOT_BIN`, or `<repo>/target/release/trikepilot`.
Every test module uses its own `--instance` numbers (2 and up) so that a
SITL a developer keeps running at instance 0 is never disturbed.
"""

import math
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

# MAVLink 2 framing, and the "all" dialect: pymavlink's ardupilotmega
# dialect lacks the standard-modes messages (AVAILABLE_MODES, CURRENT_MODE,
# MAV_CMD_DO_SET_STANDARD_MODE); "all" includes ardupilotmega and those.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

DIALECT = "all"
mavutil.set_dialect(DIALECT)
mavlink = mavutil.mavlink

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("TRIKEPILOT_BIN") or REPO / "target" / "release" / "trikepilot")

GCS_SYSID = 255
GCS_COMPID = 190

# Rover mode numbers (custom_mode).
MANUAL, STEERING, HOLD, AUTO, RTL, GUIDED = 0, 3, 4, 10, 11, 15

# MAV_PARAM_TYPE values.
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
PARAM_INT_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8,
    mavlink.MAV_PARAM_TYPE_INT8,
    mavlink.MAV_PARAM_TYPE_UINT16,
    mavlink.MAV_PARAM_TYPE_INT16,
    mavlink.MAV_PARAM_TYPE_UINT32,
    mavlink.MAV_PARAM_TYPE_INT32,
}

HAVE_PARAM_ERROR = hasattr(mavlink, "MAVLINK_MSG_ID_PARAM_ERROR")

RESULT_NAMES = {
    v: k for k, v in vars(mavlink).items() if k.startswith("MAV_RESULT_") and isinstance(v, int) and k != "MAV_RESULT_ENUM_END"
}


def result_name(result):
    return RESULT_NAMES.get(result, str(result))


def tcp_port(instance):
    return 5760 + 10 * instance


def udp_port(instance):
    return 14550 + 10 * instance


def port_accepts(port, host="127.0.0.1", timeout=0.2):
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def udp_port_free(port, host="127.0.0.1"):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


# --------------------------------------------------------------------------
# The process


_ALL_SITLS = []


class Sitl:
    """One `trikepilot sitl` process."""

    def __init__(self, instance, state_dir, log_path, speedup=1, defaults=None, home=None, extra=()):
        self.instance = instance
        self.state_dir = Path(state_dir)
        self.log_path = Path(log_path)
        self.speedup = speedup
        self.defaults = defaults
        self.home = home
        self.extra = list(extra)
        self.proc = None
        self.conns = []
        self.started_at = None
        self.stopped_at = None
        self.state_dir.mkdir(parents=True, exist_ok=True)
        _ALL_SITLS.append(self)

    @property
    def tcp_port(self):
        return tcp_port(self.instance)

    @property
    def udp_port(self):
        return udp_port(self.instance)

    @property
    def sysid(self):
        return self.instance + 1

    def args(self, wipe=False):
        a = [
            str(BIN), "sitl",
            "--instance", str(self.instance),
            "--state-dir", str(self.state_dir),
            "--speedup", str(self.speedup),
        ]
        if self.defaults is not None:
            a += ["--defaults", str(self.defaults)]
        if wipe:
            a.append("--wipe")
        if self.home is not None:
            # "=" form: a negative latitude must not look like an option.
            a.append("--home=" + ",".join(str(x) for x in self.home))
        return a + self.extra

    def start(self, wipe=False, timeout=20.0):
        assert BIN.exists(), f"trikepilot binary not found at {BIN} (build it with `cargo build --release` or set TRIKEPILOT_BIN)"
        assert self.proc is None or self.proc.poll() is not None, "already running"
        assert not port_accepts(self.tcp_port), (
            f"something already listens on TCP {self.tcp_port} (instance {self.instance}); stop it before running the tests"
        )
        args = self.args(wipe=wipe)
        with open(self.log_path, "ab") as log:
            log.write(("\n===== start: " + " ".join(args) + "\n").encode())
            log.flush()
            self.proc = subprocess.Popen(
                args,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=log,
                start_new_session=True,
            )
        self.started_at = time.time()
        self.stopped_at = None
        deadline = time.monotonic() + timeout
        while not port_accepts(self.tcp_port):
            rc = self.proc.poll()
            assert rc is None, f"trikepilot exited with status {rc} during start-up:\n{self.log_tail()}"
            assert time.monotonic() < deadline, f"TCP port {self.tcp_port} not accepting after {timeout} s:\n{self.log_tail()}"
            time.sleep(0.05)
        conn = self.connect()
        hb = wait_heartbeat(conn, timeout=max(1.0, deadline - time.monotonic()))
        assert hb is not None, f"no HEARTBEAT from system {self.sysid} within {timeout} s of start:\n{self.log_tail()}"
        self.close_conn(conn)
        return self

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def stop(self, sig=signal.SIGTERM, timeout=5.0):
        for c in list(self.conns):
            self.close_conn(c)
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        # Anything the process left in its own session (it was started in a
        # new one, so the group id is its pid).
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.stopped_at = time.time()
        rc = self.proc.returncode
        return rc

    def kill(self):
        """SIGKILL: no chance to save anything on the way out."""
        return self.stop(sig=signal.SIGKILL)

    def restart(self, wipe=False):
        self.stop()
        # The port must be released before the next start.
        deadline = time.monotonic() + 5
        while port_accepts(self.tcp_port) and time.monotonic() < deadline:
            time.sleep(0.05)
        return self.start(wipe=wipe)

    def connect(self, source_system=GCS_SYSID, source_component=GCS_COMPID):
        c = connect(self.tcp_port, source_system=source_system, source_component=source_component, target_system=self.sysid)
        self.conns.append(c)
        return c

    def close_conn(self, c):
        try:
            c.close()
        except Exception:
            pass
        if c in self.conns:
            self.conns.remove(c)

    def log_text(self):
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, lines=150):
        return "\n".join(self.log_text().splitlines()[-lines:])


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item.stash[_started_key] = time.time()


_started_key = pytest.StashKey[float]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.failed:
        return
    since = item.stash.get(_started_key, 0.0)
    for s in _ALL_SITLS:
        if s.started_at is None:
            continue
        if s.stopped_at is not None and s.stopped_at < since:
            continue
        report.sections.append((f"trikepilot instance {s.instance} log ({s.log_path.name})", s.log_tail()))


def make_sitl(tmp_dir, instance, **kw):
    tmp_dir = Path(tmp_dir)
    return Sitl(
        instance,
        state_dir=kw.pop("state_dir", tmp_dir / f"state{instance}"),
        log_path=kw.pop("log_path", tmp_dir / f"trikepilot{instance}.log"),
        **kw,
    )


@pytest.fixture
def sitl_factory(tmp_path):
    """Function-scoped: make (not yet started) Sitl objects; all stopped at teardown."""
    made = []

    def factory(instance, **kw):
        s = make_sitl(tmp_path, instance, **kw)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.stop()


# --------------------------------------------------------------------------
# Links and messages


def _history_hook(conn, msg):
    if msg.get_type() != "BAD_DATA":
        msg._wall = time.monotonic()
        conn.history.append(msg)


def _attach(conn, target_system):
    conn.history = []
    conn.message_hooks.append(_history_hook)
    if target_system is not None:
        conn.target_system = target_system
    return conn


def connect(port, source_component=GCS_COMPID, source_system=GCS_SYSID, target_system=None):
    """A TCP client link to 127.0.0.1:port; every received message is kept in `conn.history`."""
    conn = mavutil.mavlink_connection(
        f"tcp:127.0.0.1:{port}",
        source_system=source_system,
        source_component=source_component,
        dialect=DIALECT,
        retries=3,
    )
    return _attach(conn, target_system)


def listen_udp(port, target_system=None):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=GCS_SYSID, source_component=GCS_COMPID, dialect=DIALECT)
    return _attach(conn, target_system)


def mark(conn):
    """A position in the link's history: pass it as `since=` to look at what arrived after it."""
    return len(conn.history)


def _types(type):
    if type is None:
        return None
    return {type} if isinstance(type, str) else set(type)


def _from_vehicle(conn, m):
    ts = conn.target_system
    return ts == 0 or m.get_srcSystem() == ts


def recv(conn, type, timeout=5.0, cond=lambda m: True, since=None):
    """The first message of `type` (from the target system) satisfying `cond`.

    With `since` (a `mark()`), messages already received after that mark count
    too; without, only messages arriving from now on.  None on timeout."""
    types = _types(type)

    def ok(m):
        return (types is None or m.get_type() in types) and _from_vehicle(conn, m) and cond(m)

    if since is not None:
        for m in conn.history[since:]:
            if ok(m):
                return m
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        m = conn.recv_match(blocking=True, timeout=min(left, 0.25))
        if m is not None and ok(m):
            return m


def pump(conn, duration):
    """Read (into history) for `duration` seconds."""
    deadline = time.monotonic() + duration
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        conn.recv_match(blocking=True, timeout=min(left, 0.25))


def collect(conn, type, duration, cond=lambda m: True, since=None):
    """All messages of `type` (None: any) from the target system received during `duration` s
    (plus, with `since`, those already received after that mark)."""
    start = mark(conn) if since is None else since
    pump(conn, duration)
    types = _types(type)
    return [
        m for m in conn.history[start:]
        if (types is None or m.get_type() in types) and _from_vehicle(conn, m) and cond(m)
    ]


def drain(conn):
    """Read whatever is already waiting, without blocking long."""
    pump(conn, 0.05)


def wait_heartbeat(conn, timeout=10.0):
    return recv(conn, "HEARTBEAT", timeout)


def send_command_long(conn, cmd, *params, target_component=1, target_system=None, confirmation=0):
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    ts = conn.target_system if target_system is None else target_system
    conn.mav.command_long_send(ts, target_component, cmd, confirmation, *p)


def command_long(conn, cmd, *params, target_component=1, target_system=None, timeout=3.0):
    """Send COMMAND_LONG; the first COMMAND_ACK for `cmd` (or None)."""
    m0 = mark(conn)
    send_command_long(conn, cmd, *params, target_component=target_component, target_system=target_system)
    return recv(conn, "COMMAND_ACK", timeout, cond=lambda a: a.command == cmd, since=m0)


def acks_after(conn, cmd, since, settle=0.3, timeout=3.0):
    """Every COMMAND_ACK for `cmd` since the mark: waits for the first, then `settle` s more."""
    first = recv(conn, "COMMAND_ACK", timeout, cond=lambda a: a.command == cmd, since=since)
    if first is None:
        return []
    pump(conn, settle)
    return [m for m in conn.history[since:] if m.get_type() == "COMMAND_ACK" and m.command == cmd and _from_vehicle(conn, m)]


def single_ack(conn, cmd, since, settle=0.3, timeout=3.0, source=(GCS_SYSID, GCS_COMPID)):
    """Assert exactly one COMMAND_ACK for `cmd`, addressed to `source`; return it."""
    acks = acks_after(conn, cmd, since, settle=settle, timeout=timeout)
    assert acks, f"no COMMAND_ACK for command {cmd} within {timeout} s"
    assert len(acks) == 1, f"expected exactly one COMMAND_ACK for command {cmd}, got {len(acks)}: {acks}"
    a = acks[0]
    assert (a.target_system, a.target_component) == source, (
        f"COMMAND_ACK for {cmd} addressed to {a.target_system}/{a.target_component}, expected {source[0]}/{source[1]}"
    )
    return a


def heartbeat_where(conn, cond, timeout=3.0, since=None):
    return recv(conn, "HEARTBEAT", timeout, cond=cond, since=since)


def wait_mode(conn, custom_mode, timeout=3.0, since=None):
    return heartbeat_where(conn, lambda h: h.custom_mode == custom_mode, timeout, since)


def armed(hb):
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def set_mode_cmd(conn, custom_mode, base=None, target_component=1):
    if base is None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return command_long(conn, mavlink.MAV_CMD_DO_SET_MODE, base, custom_mode, target_component=target_component)


def last_heartbeat(conn, timeout=3.0):
    """The latest HEARTBEAT already received (after reading what is waiting), else the next one."""
    drain(conn)
    for m in reversed(conn.history):
        if m.get_type() == "HEARTBEAT" and _from_vehicle(conn, m):
            return m
    return wait_heartbeat(conn, timeout)


def ensure_manual_disarmed(conn):
    """Bring the vehicle back to MANUAL, disarmed (for tests sharing a vehicle)."""
    hb = last_heartbeat(conn)
    assert hb is not None, "no HEARTBEAT"
    if hb.custom_mode == MANUAL and not armed(hb):
        return
    m0 = mark(conn)
    if armed(hb):
        command_long(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    if hb.custom_mode != MANUAL:
        set_mode_cmd(conn, MANUAL)
    hb = heartbeat_where(conn, lambda h: h.custom_mode == MANUAL and not armed(h), 3, since=m0)
    assert hb is not None, "could not return the vehicle to MANUAL, disarmed"


def statustext_after(conn, since, timeout=2.0, cond=lambda m: True):
    return recv(conn, "STATUSTEXT", timeout, cond=cond, since=since)


# --- parameters -----------------------------------------------------------


def _name(name):
    return name.encode("ascii") if isinstance(name, str) else name


def param_read(conn, name=None, index=-1, timeout=3.0):
    """PARAM_REQUEST_READ by name (index −1) or by index; the matching PARAM_VALUE or None."""
    m0 = mark(conn)
    conn.mav.param_request_read_send(conn.target_system, 1, _name(name or ""), index)
    if index >= 0 and not name:
        cond = lambda m: m.param_index == index  # noqa: E731
    else:
        cond = lambda m: m.param_id == name  # noqa: E731
    return recv(conn, "PARAM_VALUE", timeout, cond=cond, since=m0)


def param_set(conn, name, value, ptype=PARAM_REAL32, timeout=3.0, target_system=None):
    """PARAM_SET; the PARAM_VALUE answering it (or None)."""
    m0 = mark(conn)
    ts = conn.target_system if target_system is None else target_system
    conn.mav.param_set_send(ts, 1, _name(name), float(value), ptype)
    return recv(conn, "PARAM_VALUE", timeout, cond=lambda m: m.param_id == name, since=m0)


def param_value(conn, name):
    pv = param_read(conn, name)
    assert pv is not None, f"no PARAM_VALUE for {name}"
    return pv.param_value


def close(a, b, tol):
    return abs(a - b) <= tol


def is_nan(x):
    return isinstance(x, float) and math.isnan(x)
