"""`trikepilot sweep` through the Dask runner: a 2-shard sweep on a local
cluster, merged, must be byte for byte the rows of the unsplit sweep."""

import json
import subprocess
import sys

from conftest import BIN, REPO

SPEC = """
name = "tiny-dask"
seed = 11
worlds = 3
thresholds = ["completed.rate >= 0.0"]
[[mission]]
file = "{square}"
max_time_s = 200
[random]
SIM_DC_GAIN = {{ dist = "uniform", min = 0.21, max = 0.39 }}
SIM_SLIP = {{ dist = "uniform", min = 0.0, max = 0.06 }}
[outage]
probability = 0.5
start_s = {{ dist = "uniform", min = 5, max = 30 }}
length_s = {{ dist = "uniform", min = 5, max = 20 }}
[[class]]
name = "rtk"
[class.random]
SIM_GPS_NOISE = {{ dist = "log-uniform", min = 0.01, max = 0.04 }}
[[class]]
name = "gnss"
worlds = 2
[class.fixed]
SIM_GPS_TYPE = 3
[class.random]
SIM_GPS_NOISE = {{ dist = "uniform", min = 0.8, max = 2.5 }}
"""


def test_two_shards_on_a_local_dask_cluster_merge_to_the_unsplit_rows(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC.format(square=REPO / "missions" / "square_20m.waypoints"))
    merged = tmp_path / "merged.jsonl"
    p = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "sweep_dask.py"),
            str(spec),
            "--shards", "2",
            "--workers", "2",
            "--bin", str(BIN),
            "--workdir", str(tmp_path / "shards"),
            "--out", str(merged),
            "--report", str(tmp_path / "report"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert "shard 0/2 ok" in p.stderr and "shard 1/2 ok" in p.stderr, p.stderr
    shards = sorted((tmp_path / "shards").glob("runs-*-of-2.jsonl"))
    assert len(shards) == 2
    assert [len(s.read_text().splitlines()) for s in shards] == [3, 2]
    whole = tmp_path / "whole.jsonl"
    w = subprocess.run(
        [str(BIN), "sweep", str(spec), "--out", str(whole), "--quiet", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
    )
    assert w.returncode == 0, w.stderr
    assert merged.read_bytes() == whole.read_bytes()
    assert len(whole.read_text().splitlines()) == 5
    merged_summary = json.loads((tmp_path / "report" / "summary.json").read_text())["summary"]
    whole_summary = json.loads(w.stdout)["summary"]
    # Equal but for the rows' file named in the replay commands.
    for s, rows in ((merged_summary, merged), (whole_summary, whole)):
        for run in s["worst"]:
            assert run.pop("replay") == f"trikepilot sweep replay {rows} {run['run_id']}"
    assert merged_summary == whole_summary
    assert (tmp_path / "report" / "index.html").exists()
