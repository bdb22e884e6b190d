"""Compile railvti's numba kernels into their on-disk cache, two processes at once.

The test command runs this before pytest. Otherwise every pytest worker compiles the kernels it
meets (about 75 s of CPU for all of them), and two workers that meet a kernel at the same time
both compile it: measured on 2 cores, a cold suite took 502 s and a warm one 433 s. With a warm
cache this script takes about a second.
"""
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _compile(group: str) -> str:
    import railvti as rv

    rng = np.random.default_rng(0)
    n = 60
    k, c, h = rng.uniform(40e6, 90e6, n), np.full(n, 50e3), rng.normal(0.0, 3e-4, n)
    for supports in ("linear", "tensionless"):
        track = rv.Track(stiffness=k, damping=c, height=h, supports=supports)
        if group == "trains":  # the general kernel alone takes as long as the rest together
            rv.simulate_pass(track, rv.Train([rv.Car.locomotive()] * 2), 30.0)
            continue
        rv.simulate_pass(track, rv.Vehicle(), 30.0)
        rv.simulate_pass(track, rv.Car.locomotive(), 30.0)
        rv.simulate_pass(rv.Track(stiffness=k, damping=c, height=h, supports=supports,
                                  two_layer=rv.TwoLayer.railfe_b70()), rv.Vehicle(), 30.0)
        w, z = rv.static_deflection(track), rv.loaded_geometry(track)
        if supports == "tensionless":  # its initialisation has a kernel of its own (local_sensitivities)
            rv.initialise(w, z - z.mean(), datum="mean-free", supports="tensionless")
    return group


if __name__ == "__main__":
    with ProcessPoolExecutor(2) as pool:
        print("numba kernels compiled (or loaded from the cache):", ", ".join(pool.map(_compile, ["trains", "cars"])))
