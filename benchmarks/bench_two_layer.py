#!/usr/bin/env python
"""Benchmark of the two-layer pass (railvti.twolayer) against the paper's, on the bundled example
section without USP.

CPU seconds of this process (``time.process_time``), the cases run interleaved (one pass of each
in turn, ``--repeats`` rounds, the minimum per case) after a JIT warm-up, so that the ratios
cancel most of a shared machine's noise. The 1/8 car at 100 km/h, dt = 1e-4 s, smooth rail.

Cases, each on the track initialised for its model from the section's day-0 measurements
(smoothing 3 m, mean-free datum):

1. the paper's pass (single layer, linear supports): the reference;
2. the single layer with tensionless supports on the linearly initialised heights (what the
   tensionless model could run on before two layers: its own initialisation refuses the data);
3. two layers (railFE's B70 pad and sleeper), linear ballast;
4. two layers, tensionless ballast, the default window (:class:`railvti.twolayer.AdaptiveWindow`:
   its ends follow the rail's response at them), and uniform windows: the adaptive window's
   widest half-window, 22 and 16 sleepers;
5. the paper's kernel on its own track with uniform windows of the adaptive window's widest and
   mean size: the cost of those windows at the paper's cost per node.

Each two-layer tensionless case and the paper's default also give the truncation error of their
window against the whole track integrated every step (``window=None``, one untimed pass each):
the largest difference of the peak sleeper (ballast) forces and of the contact force, in wheel
loads.

Usage::

    python benchmarks/bench_two_layer.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import time
import warnings

import numpy as np

import railvti as rv
from railvti.sleeper import TwoLayer

SPEED = 100 / 3.6
DT = 1e-4


def tracks():
    from railvti.data.synthetic import load_example_data
    sec = load_example_data()["no_usp"]
    args = (sec.deflection, sec.geometry[0], sec.spacing)
    opts = dict(datum="mean-free", smoothing=3.0)
    paper, _ = rv.initialise(*args, **opts)
    two_lin, _ = rv.initialise(*args, **opts, two_layer=TwoLayer.railfe_b70())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the data are matched to 0.15 mm, see theory
        two_ten, _ = rv.initialise(*args, **opts, supports="tensionless", two_layer=TwoLayer.railfe_b70())
    return paper, two_lin, two_ten


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    veh = rv.Vehicle()
    paper, two_lin, two_ten = tracks()
    adaptive = rv.simulate_pass(two_ten, veh, SPEED, DT)  # its widest and mean window
    widest = adaptive.info["window"]
    mean_w = int(round((adaptive.info["window_nodes"] - 2) / 2))
    cases = {"paper (single layer, linear)": (paper, "auto"),
             "single layer, tensionless, linear heights": (dataclasses.replace(paper, supports="tensionless"), "auto"),
             "two layers, linear ballast": (two_lin, "auto"),
             "two layers, tensionless ballast (adaptive window)": (two_ten, "auto"),
             f"two layers, tensionless ballast, uniform window {widest} (adaptive's widest)": (two_ten, widest),
             "two layers, tensionless ballast, uniform window 22": (two_ten, 22),
             "two layers, tensionless ballast, uniform window 16": (two_ten, 16),
             f"paper's kernel, uniform window {widest}": (paper, widest),
             f"paper's kernel, uniform window {mean_w} (adaptive's mean size)": (paper, mean_w)}
    results = {name: rv.simulate_pass(tr, veh, SPEED, DT, window=w) for name, (tr, w) in cases.items()}  # warm-up
    whole = {id(tr): rv.simulate_pass(tr, veh, SPEED, DT, window=None) for tr in (paper, two_ten)}
    best = dict.fromkeys(cases, np.inf)
    for _ in range(a.repeats):
        for name, (tr, w) in cases.items():
            t = time.process_time()
            rv.simulate_pass(tr, veh, SPEED, DT, window=w)
            best[name] = min(best[name], time.process_time() - t)
    base = best["paper (single layer, linear)"]
    for name, t in best.items():
        r, (tr, w) = results[name], cases[name]
        extra = ""
        if id(tr) in whole and tr.tensionless or (tr is paper and w == "auto"):
            ref = whole[id(tr)]
            extra = (f", against the whole track: peak forces {np.max(np.abs(r.peak_sleeper_force - ref.peak_sleeper_force)) / 103e3:.1e}, "
                     f"contact force {np.max(np.abs(r.contact_force - ref.contact_force)) / 103e3:.1e} of the wheel load")
        print(f"{name}: {t:.3f} s, {t / base:.2f} x, window {r.info['window']}, {r.info['kernel']} kernel{extra}")
    print(f"adaptive window of the two-layer track: widest half-window {widest} sleepers, mean "
          f"{adaptive.info['window_nodes']:.1f} nodes (the paper's default: {2 * results['paper (single layer, linear)'].info['window'] + 2})")


if __name__ == "__main__":
    main()
