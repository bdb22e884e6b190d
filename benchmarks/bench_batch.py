#!/usr/bin/env python
"""Batch runner throughput against the number of workers on a LocalCluster.

The acceptance case of issue 5: a 100 km line (200 sections x 500 m cores, overlaps by the
rule of :func:`railvti.lines.overlap_rule`) with the 350-day settlement loop (19 output days,
one pass and one settlement update per interval, as the paper's 19 geometry runs), run through
:func:`railvti.lines.line_tasks` + :func:`railvti.batch.run_tasks` on a LocalCluster of 1 and of
2 worker processes (1 thread each). Timed: the run (submission to the last stored file, with
the client writing every result), excluding cluster start-up (timed separately) and after a
JIT warm-up of every worker. Reports time, sections per second, speed-up and the ratio
t(2 workers) / t(1 worker) (acceptance: <= 0.6).

Usage::

    python benchmarks/bench_batch.py                       # acceptance case, 1 and 2 workers
    python benchmarks/bench_batch.py --sections 20         # quick
    python benchmarks/bench_batch.py --workers 1 2 --repeats 3
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from functools import partial

import numpy as np

import railvti as rv
from railvti.batch import read_index, run_tasks
from railvti.irregularity import german_psd, lognormal_field, profile_from_psd
from railvti.lines import line_tasks, stitch

SPACING = 0.6
SPEED = 100 / 3.6


def make_line(n_sleepers, seed=1):
    rng = np.random.default_rng(seed)
    k = lognormal_field(n_sleepers, 64.7e6, 0.3, 0.0, SPACING, rng=rng)
    h = profile_from_psd(n_sleepers, SPACING, partial(german_psd, level="high"), rng=rng, target_std=1.5e-3)
    return k, h


def _warm():
    """Run on every worker: JIT load/compile of the pass kernel and the static solver."""
    tr = rv.Track(stiffness=np.full(50, 64.7e6), spacing=SPACING)
    rv.simulate_pass(tr, rv.Vehicle.locomotive(), SPEED)
    rv.loaded_geometry(tr)
    return os.getpid()


def run_once(tasks, n_workers, dt_label=""):
    from distributed import Client, LocalCluster
    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    client = Client(cluster)
    client.run(_warm)
    t_start = time.perf_counter() - t0
    store = tempfile.mkdtemp(prefix="railvti-bench-")
    try:
        t1 = time.perf_counter()
        load0 = os.getloadavg()[0]
        c1 = time.process_time()
        files = run_tasks(tasks, store, scheduler=client)
        t_run = time.perf_counter() - t1
        client_cpu = time.process_time() - c1  # client and (LocalCluster) scheduler threads
        load1 = os.getloadavg()[0]
        entries = read_index(store)["tasks"].values()
        cpu = sum(e.get("cpu_s", 0.0) for e in entries)
        busy = sum(e.get("elapsed_s", 0.0) for e in entries)
        t2 = time.perf_counter()
        line = stitch([files[t.name] for t in tasks], SPACING)
        t_stitch = time.perf_counter() - t2
    finally:
        client.close()
        cluster.close()
        shutil.rmtree(store, ignore_errors=True)
    return dict(workers=n_workers, startup_s=t_start, run_s=t_run, stitch_s=t_stitch, task_cpu_s=cpu,
                client_cpu_s=client_cpu,
                task_wall_s=busy, load=(load0, load1),
                sigma_end_mm=float(line.sigma[-1]) * 1e3 if "day" in line.dims else float(line.sigma) * 1e3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sections", type=int, default=200)
    ap.add_argument("--section-length", type=float, default=500.0, help="core length [m]")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=1, help="runs per worker count (median reported)")
    ap.add_argument("--days", type=float, default=350.0)
    ap.add_argument("--runs", type=int, default=19, help="output days (one pass and update each)")
    ap.add_argument("--pass-only", action="store_true", help="one pass per section instead of the loop")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args(argv)

    per = int(round(args.section_length / SPACING))
    n = args.sections * per
    k, h = make_line(n)
    loop = {} if args.pass_only else dict(settlement=rv.LinearHettler(3e-9), traffic=rv.Traffic.from_mgt(0.07, 21),
                                          days=np.linspace(0.0, args.days, args.runs))
    tasks, secs = line_tasks(k, h, spacing=SPACING, speed=SPEED, section_length=args.section_length, **loop)
    simulated = sum(s.n_sleepers for s in secs) * SPACING / 1e3
    print(f"# railvti batch throughput: {len(tasks)} sections x {args.section_length:g} m = {n * SPACING / 1e3:.1f} km "
          f"(simulated incl. overlaps {simulated:.1f} km), "
          f"{'one pass' if args.pass_only else f'{args.days:g}-day loop, {args.runs} output days'}; "
          f"load average at start {os.getloadavg()[0]:.2f}, {os.cpu_count()} logical CPUs\n")
    rows = []
    for w in args.workers:
        reps = [run_once(tasks, w) for _ in range(args.repeats)]
        run = float(np.median([r["run_s"] for r in reps]))
        rows.append(dict(workers=w, run_s=run, runs=[r["run_s"] for r in reps],
                         startup_s=float(np.median([r["startup_s"] for r in reps])),
                         stitch_s=float(np.median([r["stitch_s"] for r in reps])),
                         sigma_end_mm=reps[0]["sigma_end_mm"],
                         task_cpu_s=float(np.median([r["task_cpu_s"] for r in reps])),
                         task_wall_s=float(np.median([r["task_wall_s"] for r in reps])),
                         client_cpu_s=float(np.median([r["client_cpu_s"] for r in reps])),
                         load=[r["load"] for r in reps]))
        print(f"  {w} worker(s): run {run:.1f} s (runs {', '.join(f'{x:.1f}' for x in rows[-1]['runs'])}), "
              f"cluster start {rows[-1]['startup_s']:.1f} s, stitch {rows[-1]['stitch_s']:.1f} s, "
              f"task CPU {rows[-1]['task_cpu_s']:.0f} s, task wall {rows[-1]['task_wall_s']:.0f} s, "
              f"client+scheduler CPU {rows[-1]['client_cpu_s']:.1f} s, "
              f"load average before/after {rows[-1]['load']}", flush=True)
    ref = next((r for r in rows if r["workers"] == 1), rows[0])
    base = ref["run_s"]
    print("\n| workers | run [s] | sections/s | speed-up | t / t(1 worker) | task CPU [s] | task CPU / task wall | "
          "client CPU [s] | CPU-bound estimate total CPU / workers [s] |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['workers']} | {r['run_s']:.1f} | {len(tasks) / r['run_s']:.2f} | {base / r['run_s']:.2f} | "
              f"{r['run_s'] / base:.3f} | {r['task_cpu_s']:.0f} | {r['task_cpu_s'] / r['task_wall_s']:.2f} | "
              f"{r['client_cpu_s']:.1f} | {r['task_cpu_s'] / r['workers']:.0f} |")
    print("\n(task CPU / task wall < 1: the workers got less than a full core each, i.e. the machine "
          "was shared; the last column is the run time the same work would take on dedicated cores)")
    print(f"\nsigma on the last day (line): {rows[0]['sigma_end_mm']:.3f} mm (same for every worker count: "
          f"{len({round(r['sigma_end_mm'], 12) for r in rows}) == 1})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(sections=len(tasks), rows=rows, load=os.getloadavg()), f, indent=1)


if __name__ == "__main__":
    main()
