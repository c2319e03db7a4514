"""Stopping the process and refusing bad command lines, end to end: SIGTERM
stops `sitl` promptly whatever the pacing, and the command line is checked
before anything starts."""

import signal
import time

from conftest import mark, recv

SLOW_INSTANCE = 60


def test_sigterm_stops_promptly_at_the_slowest_speedup(sitl_factory, tmp_path):
    # The slowest pacing and the longest loop period: one tick every 2 s of
    # wall time. A stop that waits for the next tick takes up to that long.
    defaults = tmp_path / "slow.parm"
    defaults.write_text("LOOP_PERIOD 0.2\n")
    s = sitl_factory(SLOW_INSTANCE, speedup=0.1, defaults=defaults)
    s.start(wipe=True, timeout=30.0)
    c = s.connect()
    # A message that comes out of a tick: the next one is a whole tick away.
    assert recv(c, "HEARTBEAT", 30.0, since=mark(c)) is not None
    t0 = time.monotonic()
    s.proc.send_signal(signal.SIGTERM)
    rc = s.proc.wait(timeout=10.0)
    took = time.monotonic() - t0
    assert rc == 0, f"exit status {rc}:\n{s.log_tail()}"
    assert took < 1.0, f"SIGTERM took {took:.2f} s to stop the process"
    assert "stopping: saving state" in s.log_text()
