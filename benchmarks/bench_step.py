#!/usr/bin/env python
"""Where a step of the paper's pass goes, and what tracks side by side in SIMD lanes could gain.

A step of the paper's kernel (:mod:`railvti.integrator`) has two kinds of work:

* latency-bound chains: the window's block-tridiagonal substitution (two chains of dependent
  2 x 2 operations, one from each end) and the wheel's contact solve (Newton on a cubic, a
  chain of divisions), plus a few scalar operations;
* node-wise loops (the window's effective load, the superposition of the wheel's unit
  responses, the Newmark update, the support forces), which the compiler already vectorises
  over the window's nodes.

Independent tracks run side by side in vector lanes share what is not node-wise: one chain of
the substitution, one step of scalar bookkeeping serve every lane. The node-wise loops do not
get cheaper: in lanes each node's work is done once per track, as now, only vectorised over the
tracks instead of over the nodes (a node loop over a flat array of 8 lanes per node is the same
loop with neighbours 8 apart). With ``v`` the node-wise work of a step and ``s`` the rest, a
batch of ``L`` lanes costs at least ``v + s / L`` per track and step, so its throughput against
one track at a time is at most ``(v + s) / (v + s / L)``, and ``(v + s) / v`` for any ``L``.

The script measures the step of the paper's pass at several windows and the substitution alone
(a chain of dependent solves on the same window matrix, its latency) at the same sizes. The
slope of the step over the window's node count minus the slope of the substitution is ``v``
per node; ``s`` is the rest of the step. The bound is optimistic: it assumes that a lanes
kernel shares all of ``s`` perfectly, the contact solve and the vehicle's step included.

Usage::

    python benchmarks/bench_step.py
"""
from __future__ import annotations

import json
import platform

import numba as nb
import numpy as np

import railvti as rv
from bench_models import cpu  # the suite's timing: CPU seconds, best of repeats
from railvti.banded import FAST, twisted_factor, twisted_solve
from railvti.contact import hertz_coefficient, solve_condensed
from railvti.integrator import default_window, node_blocks

SPEED = 100 / 3.6
DT = 1e-4
REPEATS = 5


@nb.njit(fastmath=FAST)
def _chained_solves(sinv, qr, rd, rr, xd, xr, n, reps):
    # each solve's right-hand side depends on the last solution, so the solves do not overlap
    for _ in range(reps):
        twisted_solve(sinv, qr, rd, rr, xd, xr, n)
        rd[0] = rd[0] + 1e-30 * xd[n // 2]


@nb.njit
def _chained_contact(df, compliance, G, reps):
    t = np.sqrt(df / G)
    acc = 0.0
    for i in range(reps):
        # a free indentation that moves a little every step, as in a pass, and depends on the
        # last solve
        d = df * (1.0 + 1e-6 * ((i & 7) - 3.5)) + 1e-30 * acc
        P, t2 = solve_condensed(d, compliance, G, t * (1.0 + 1e-7))
        acc += P
        t = t2
    return acc


def _solve_ns(track, nodes, reps=1_000_000):
    """Latency of the window's substitution: chained solves on this track's window matrix."""
    a0c, a1c = 1.0 / (0.25 * DT * DT), 0.5 / (0.25 * DT)
    ar, Bc = node_blocks(track.rail, track.spacing, a0c, a1c)[4:6]
    a00 = ar[0] + track.stiffness[:nodes] + a1c * track.damping[:nodes]
    sinv = np.zeros((3, nodes))
    qr = np.zeros((4, nodes))
    twisted_factor(a00, ar[1], ar[2], Bc.reshape(2, 2), sinv, qr)
    rd, rr = np.random.default_rng(1).random((2, nodes))
    xd, xr = np.zeros(nodes), np.zeros(nodes)
    t, _ = cpu(lambda: _chained_solves(sinv, qr, rd, rr, xd, xr, nodes, reps), 3)
    return t / reps * 1e9


def main():
    n = 1668  # 1 km
    track = rv.Track(stiffness=np.full(n, 64.7e6))
    veh = rv.Vehicle.locomotive()
    W0 = default_window(track)
    windows = sorted({4, W0, 10, 17, 25})
    step, solve = [], []
    for W in windows:
        t, res = cpu(lambda: rv.simulate_pass(track, veh, SPEED, DT, window=W), REPEATS)
        step.append(t / res.info["n_steps"] * 1e9)
        solve.append(_solve_ns(track, 2 * W + 2))
    nodes = 2 * np.array(windows) + 2  # the wheel's bay and W sleepers either side
    G = hertz_coefficient(veh.wheel_radius)
    P0 = veh.static_wheel_load
    reps = 1_000_000
    contact_s, _ = cpu(lambda: _chained_contact(G * P0 ** (2 / 3) + 1e-9 * P0, 1e-9, G, reps), 3)
    contact_ns = contact_s / reps * 1e9

    # per node: the step's slope minus the substitution's slope is the node-wise work that
    # lanes cannot share; everything else (the substitution, the contact solve, the step's
    # fixed scalar work) they could share at best
    b_step = np.polyfit(nodes, step, 1)[0]
    b_solve = np.polyfit(nodes, solve, 1)[0]
    i0 = windows.index(W0)
    v = (b_step - b_solve) * nodes[i0]
    rest = step[i0] - v
    print("window  nodes  step [ns]  substitution alone [ns]")
    for W, m, st, so in zip(windows, nodes, step, solve):
        print(f"{W:6d} {m:6d} {st:10.0f} {so:12.0f}")
    print(f"slopes: step {b_step:.1f} ns per node, substitution {b_solve:.1f} ns per node; "
          f"contact solve alone {contact_ns:.0f} ns")
    print(f"default window {W0} ({nodes[i0]} nodes): {step[i0]:.0f} ns per step, of which node-wise "
          f"work v = {v:.0f} ns and the rest s = {rest:.0f} ns")
    bounds = {L: step[i0] / (v + rest / L) for L in (4, 8, 16)}
    for L, bd in bounds.items():
        print(f"  a batch of {L:2d} tracks in lanes: at most {bd:.2f} x the throughput of one track at a time")
    print(f"  any number of lanes: at most {step[i0] / v:.2f} x")
    print(json.dumps(dict(machine=platform.machine(), python=platform.python_version(), windows=windows,
                          step_ns=step, solve_ns=solve, contact_ns=contact_ns, node_wise_ns=v,
                          bounds={str(k): b for k, b in bounds.items()}, bound_any=step[i0] / v)))


if __name__ == "__main__":
    main()
