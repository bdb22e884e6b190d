#!/usr/bin/env python
"""Benchmark of one vehicle pass (railvti.simulate_pass) against track length.

Times one pass of the paper's locomotive at 100 km/h, dt = 1e-4 s, default moving window and
condensed coupling over uniform and random tracks of 0.5 ... 20 km, reports the median over
several runs (after a JIT warm-up), the ratio time(2 km) / time(1 km) (2.0 for a cost linear in
the track length), and the peak memory of one 10 km pass, measured in a fresh subprocess:

* ``tracemalloc`` peak: allocations made through Python's allocators, which includes numpy
  arrays created from Python (NOT arrays allocated inside numba-compiled code, which use
  numba's own runtime allocator);
* ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` before and after the pass: the process's
  resident-set high-water mark, which sees everything.

Usage::

    python benchmarks/bench_pass.py            # full table (about a minute)
    python benchmarks/bench_pass.py --quick    # 0.5, 1, 2 km only, 2 km memory case
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
import tracemalloc
from functools import partial

import numpy as np

import railvti as rv
from railvti.irregularity import german_psd, lognormal_field, profile_from_psd

SPACING = 0.6
K_MEAN = 64.7e6          # N/m, support stiffness without USP (MODEL.md section 4)
K_COV = 0.3              # random tracks: 30 % sleeper-to-sleeper stiffness scatter
H_STD = 1.5e-3           # random tracks: height profile sigma [m], EN 13848 D1 band
SPEED = 100 / 3.6
DT = 1e-4


def make_track(length_km: float, kind: str, seed: int = 1) -> rv.Track:
    n = int(round(length_km * 1000 / SPACING)) + 1
    if kind == "uniform":
        return rv.Track(stiffness=np.full(n, K_MEAN), spacing=SPACING)
    rng = np.random.default_rng(seed)
    k = lognormal_field(n, K_MEAN, K_COV, 0.0, SPACING, rng=rng)
    h = profile_from_psd(n, SPACING, partial(german_psd, level="high"), rng=rng, target_std=H_STD)
    return rv.Track(stiffness=k, height=h, spacing=SPACING)


def run_pass(track):
    return rv.simulate_pass(track, rv.Vehicle.locomotive(), speed=SPEED, dt=DT)


def warm_up(seconds: float = 3.0):
    """Compile (or load) the kernels, then keep passing for ``seconds``: on the shared virtual
    machine the first second or two of sustained load run up to 1.5x slower (the vCPU's clock
    and caches settle), which would otherwise fall on the first cases of the table."""
    t = time.perf_counter()
    tr = make_track(0.1, "random")
    run_pass(tr)
    rv.static_deflection(tr)
    compile_time = time.perf_counter() - t
    busy = make_track(0.5, "random")
    t = time.perf_counter()
    while time.perf_counter() - t < seconds:
        run_pass(busy)
    return compile_time


def time_case(length_km, kind, repeats):
    track = make_track(length_km, kind)
    times = []
    res = None
    for _ in range(repeats):
        t = time.perf_counter()
        res = run_pass(track)
        times.append(time.perf_counter() - t)
    return dict(length_km=length_km, kind=kind, n_sleepers=track.n_sleepers,
                n_steps=res.info["n_steps"], window=res.info["window"],
                median=float(np.median(times)), min=float(np.min(times)), max=float(np.max(times)))


def _proc_status(field):
    """VmRSS / VmHWM of this process in bytes from /proc (Linux), else None."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _reset_hwm():
    """Reset the kernel's peak-RSS mark VmHWM (Linux >= 4.0); ru_maxrss is not reset by this."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def memory_child(length_km, kind):
    """Run in a fresh process: peak memory of one pass (after warm-up)."""
    warm_up()
    track = make_track(length_km, kind)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    vmrss0 = _proc_status("VmRSS")
    hwm_reset = _reset_hwm()
    tracemalloc.start()
    res = run_pass(track)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    hwm1 = _proc_status("VmHWM") if hwm_reset else None
    out_bytes = sum(a.nbytes for a in (res.time, res.position, res.contact_force, res.wheel_displacement,
                                       res.peak_sleeper_force, res.static_sleeper_force))
    scale = 1024 if sys.platform != "darwin" else 1  # ru_maxrss: KiB on Linux, bytes on macOS
    print(json.dumps(dict(tracemalloc_peak=peak, maxrss_before=rss0 * scale, maxrss_after=rss1 * scale,
                          result_bytes=out_bytes, n_steps=res.info["n_steps"],
                          vmrss_before=vmrss0, vmhwm_after=hwm1)))


def measure_memory(length_km, kind):
    cmd = [sys.executable, os.path.abspath(__file__), "--memory-child", str(length_km), kind]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def machine():
    import numba
    import scipy
    return (f"{platform.platform()}, {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} logical CPUs; Python {platform.python_version()}, numpy {np.__version__}, "
            f"scipy {scipy.__version__}, numba {numba.__version__}, "
            f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'default')}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.5, 1 and 2 km only; memory case 2 km")
    ap.add_argument("--repeats", type=int, default=None, help="runs per case (default 5, --quick 3)")
    ap.add_argument("--lengths", type=float, nargs="+", default=None, help="track lengths [km]")
    ap.add_argument("--memory-length", type=float, default=None, help="memory case length [km] (default 10)")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--memory-child", nargs=2, metavar=("KM", "KIND"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.memory_child:
        memory_child(float(args.memory_child[0]), args.memory_child[1])
        return

    lengths = args.lengths or ([0.5, 1, 2] if args.quick else [0.5, 1, 2, 5, 10, 20])
    repeats = args.repeats or (3 if args.quick else 5)
    mem_km = args.memory_length or (2.0 if args.quick else 10.0)

    print(f"# railvti {rv.__version__}: one pass, locomotive, {SPEED * 3.6:.0f} km/h, dt = {DT:g} s, "
          f"default window, condensed coupling\n")
    print(f"Machine: {machine()}; load average at start {os.getloadavg()[0]:.2f} "
          "(timings are wall clock: other processes on the machine inflate them)\n")
    print(f"JIT warm-up (compile or load cache): {warm_up():.2f} s; median of {repeats} runs per case. "
          f"Random track: log-normal stiffness, mean {K_MEAN / 1e6:.1f} kN/mm, CoV {K_COV:.0%}; "
          f"heights sigma {H_STD * 1e3:.1f} mm (German high spectrum, D1 band). "
          f"Uniform: {K_MEAN / 1e6:.1f} kN/mm.\n")

    # the memory child runs FIRST: Linux children inherit the parent's ru_maxrss at fork, so the
    # parent must not yet hold the big results of the timing cases
    m = None if args.no_memory else measure_memory(mem_km, "random")
    rows = [time_case(L, kind, repeats) for L in lengths for kind in ("uniform", "random")]
    print("| track | length [km] | sleepers | steps | window | median [s] | min [s] | max [s] | us/step | s/km |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['kind']} | {r['length_km']:g} | {r['n_sleepers']} | {r['n_steps']} | {r['window']} | "
              f"{r['median']:.3f} | {r['min']:.3f} | {r['max']:.3f} | {1e6 * r['median'] / r['n_steps']:.3f} | "
              f"{r['median'] / r['length_km']:.3f} |")
    med = {(r["kind"], r["length_km"]): r["median"] for r in rows}
    mins = {(r["kind"], r["length_km"]): r["min"] for r in rows}
    print()
    for kind in ("uniform", "random"):
        if (kind, 1.0) in med and (kind, 2.0) in med:
            print(f"- time(2 km) / time(1 km), {kind}: {med[(kind, 2.0)] / med[(kind, 1.0)]:.3f} of the medians, "
                  f"{mins[(kind, 2.0)] / mins[(kind, 1.0)]:.3f} of the minima (2.0 = linear in the track length)")

    if m is not None:
        MB = 1024 ** 2
        print(f"\nPeak memory of one {mem_km:g} km random pass ({m['n_steps']} steps), fresh process:\n")
        print("| measure | MB |")
        print("|---|---:|")
        print(f"| tracemalloc peak during the pass (Python/numpy allocations) | {m['tracemalloc_peak'] / MB:.1f} |")
        print(f"| result arrays (time, position, contact force, wheel displacement, peaks) | {m['result_bytes'] / MB:.1f} |")
        print(f"| ru_maxrss before the pass (after import, warm-up, track built; includes what the "
              f"process inherited at fork) | {m['maxrss_before'] / MB:.1f} |")
        print(f"| ru_maxrss after the pass | {m['maxrss_after'] / MB:.1f} |")
        print(f"| increase of ru_maxrss due to the pass | {(m['maxrss_after'] - m['maxrss_before']) / MB:.1f} |")
        if m.get("vmrss_before") and m.get("vmhwm_after"):
            print(f"| VmRSS before the pass (/proc) | {m['vmrss_before'] / MB:.1f} |")
            print(f"| VmHWM during the pass (peak RSS, mark reset just before it) | {m['vmhwm_after'] / MB:.1f} |")
            print(f"| peak RSS increase due to the pass (VmHWM - VmRSS before) | "
                  f"{(m['vmhwm_after'] - m['vmrss_before']) / MB:.1f} |")


if __name__ == "__main__":
    main()
