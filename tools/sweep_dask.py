#!/usr/bin/env python3
"""Run a `trikepilot sweep` in shards on a Dask cluster, then merge them.

Each shard is one call of the binary (`trikepilot sweep SPEC --shard K/N`),
submitted as a Dask task; the shards' rows are merged with `trikepilot
sweep merge`, which gives exactly the rows and summary of the unsplit
sweep. Dask only schedules: the simulation is the binary's, on every
core of each worker (`--threads-per-shard`).

    python3 tools/sweep_dask.py sweeps/field-rtk.toml --shards 8            # a LocalCluster
    python3 tools/sweep_dask.py sweeps/field-rtk.toml --shards 64 \\
        --scheduler tcp://scheduler:8786 --workdir /shared/sweep          # a running cluster
    python3 tools/sweep_dask.py sweeps/field-rtk.toml --shards 64 \\
        --jobqueue slurm --jobs 8 --cores 16 --memory 8GB --walltime 01:00:00

On a cluster the binary, the spec, its missions and --workdir must be at
the same paths on every worker (a shared file system). docs/robustness.md
has the whole procedure.
"""

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def default_binary():
    env = os.environ.get("TRIKEPILOT_BIN")
    if env:
        return env
    built = REPO / "target" / "release" / "trikepilot"
    if built.exists():
        return str(built)
    return shutil.which("trikepilot") or "trikepilot"


def run_shard(binary, spec, index, count, out, threads, extra):
    """One shard, on a worker: the binary's exit status and its stderr's end.

    A shard does not fail on the spec's thresholds (they are checked on the
    merge), so a non-zero status is an error.
    """
    cmd = [binary, "sweep", spec, "--shard", f"{index}/{count}", "--out", out, "--quiet"]
    if threads:
        cmd += ["--threads", str(threads)]
    cmd += list(extra)
    started = time.monotonic()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return {
        "index": index,
        "returncode": p.returncode,
        "stderr": p.stderr[-2000:],
        "out": out,
        "seconds": time.monotonic() - started,
    }


def make_cluster(args):
    """A client on the scheduler asked for, a dask-jobqueue cluster, or a LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), None
    if args.jobqueue:
        import dask_jobqueue  # only needed for batch systems

        kinds = {"slurm": dask_jobqueue.SLURMCluster, "pbs": dask_jobqueue.PBSCluster}
        kw = {"cores": args.cores, "memory": args.memory, "processes": 1}
        if args.queue:
            kw["queue"] = args.queue
        if args.account:
            kw["account"] = args.account
        if args.walltime:
            kw["walltime"] = args.walltime
        cluster = kinds[args.jobqueue](**kw)
        cluster.scale(jobs=args.jobs)
        return Client(cluster), cluster
    cluster = LocalCluster(
        n_workers=args.workers,
        threads_per_worker=1,
        processes=not args.no_processes,
        dashboard_address=args.dashboard,
    )
    return Client(cluster), cluster


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="the sweep spec (TOML)")
    ap.add_argument("--shards", type=int, default=None, help="number of shards (default: 4 per worker)")
    ap.add_argument("--bin", default=default_binary(), help="the trikepilot binary (default: $TRIKEPILOT_BIN, target/release/trikepilot, or PATH)")
    ap.add_argument("--workdir", default="sweep-shards", help="where the shards' rows go (shared by all workers on a cluster)")
    ap.add_argument("--out", default="runs.jsonl", help="the merged rows")
    ap.add_argument("--csv", help="the merged rows as CSV")
    ap.add_argument("--report", help="folder for the merged report (index.html)")
    ap.add_argument("--threads-per-shard", type=int, default=None, help="threads of each shard's process (default: the binary's, one per core)")
    ap.add_argument("--worlds", type=int, help="worlds per class, instead of the spec's")
    ap.add_argument("--seed", type=int, help="seed, instead of the spec's")
    ap.add_argument("--params", help="parameter file over the spec's (the tuning under test)")
    g = ap.add_argument_group("cluster")
    g.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:8786); default: a LocalCluster")
    g.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster: worker processes")
    g.add_argument("--no-processes", action="store_true", help="LocalCluster: workers as threads of this process")
    g.add_argument("--dashboard", default=None, help="LocalCluster: dashboard address (e.g. :8787); default none")
    g.add_argument("--jobqueue", choices=["slurm", "pbs"], help="start workers as batch jobs with dask-jobqueue")
    g.add_argument("--jobs", type=int, default=1, help="dask-jobqueue: batch jobs")
    g.add_argument("--cores", type=int, default=1, help="dask-jobqueue: cores per job")
    g.add_argument("--memory", default="4GB", help="dask-jobqueue: memory per job")
    g.add_argument("--queue", help="dask-jobqueue: queue or partition")
    g.add_argument("--account", help="dask-jobqueue: account")
    g.add_argument("--walltime", help="dask-jobqueue: wall time per job (HH:MM:SS)")
    args = ap.parse_args(argv)

    from dask.distributed import as_completed

    extra = []
    if args.worlds is not None:
        extra += ["--worlds", str(args.worlds)]
    if args.seed is not None:
        extra += ["--seed", str(args.seed)]
    if args.params:
        extra += ["--params", str(Path(args.params).resolve())]
    spec = str(Path(args.spec).resolve())
    workdir = Path(args.workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    client, cluster = make_cluster(args)
    try:
        shards = args.shards or max(1, 4 * len(client.scheduler_info().get("workers", {})) or 4)
        outs = [str(workdir / f"runs-{k}-of-{shards}.jsonl") for k in range(shards)]
        for o in outs:
            Path(o).unlink(missing_ok=True)
        print(f"sweep_dask: {shards} shard(s) of {args.spec} on {client.dashboard_link or client.scheduler.address}", file=sys.stderr)
        futures = [
            client.submit(run_shard, args.bin, spec, k, shards, outs[k], args.threads_per_shard, extra, key=f"sweep-shard-{k}-of-{shards}-{os.getpid()}", pure=False)
            for k in range(shards)
        ]
        failed = []
        started = time.monotonic()
        for done, fut in enumerate(as_completed(futures), 1):
            r = fut.result()
            status = "ok" if r["returncode"] == 0 else f"FAILED (exit {r['returncode']})"
            print(f"sweep_dask: shard {r['index']}/{shards} {status} in {r['seconds']:.1f} s ({done}/{shards} done, {time.monotonic() - started:.0f} s)", file=sys.stderr)
            if r["returncode"] != 0:
                failed.append(r)
                sys.stderr.write(r["stderr"])
        if failed:
            print(f"sweep_dask: {len(failed)} shard(s) failed; not merging", file=sys.stderr)
            return 2
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    cmd = [args.bin, "sweep", "merge", *outs, "--spec", spec, "--out", args.out]
    if args.worlds is not None:
        cmd += ["--worlds", str(args.worlds)]
    if args.csv:
        cmd += ["--csv", args.csv]
    if args.report:
        cmd += ["--report", args.report]
    # The merge prints the summary and exits non-zero when a threshold fails.
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main())
