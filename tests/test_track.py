"""Unit tests of railvti.track (element matrices, assembly, static solver), railvti.banded,
the rail and vehicle presets, and the input checks.

Hand values are those of MODEL.md section 3 (paper eqs. 4-15); the static solver is checked
against the continuous Winkler beam and against the independent reference implementation
(tests/reference/vti_reference.py: brute-force FE and the classical flexibility method).
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

import railvti as rv
from railvti import banded
from railvti.track import (BANDWIDTH, G, assemble, element_mass, element_self_weight,
                           element_stiffness, hermite, self_weight_load, winkler_parameters)

try:
    from reference.vti_reference import flexibility_static, reference_static
except ImportError:  # pragma: no cover - depends on the pytest import mode
    sys.path.insert(0, os.path.dirname(__file__))
    from reference.vti_reference import flexibility_static, reference_static

EI = 2.1e11 * 3.055e-5
L = 0.6
RHOA = 7850.0 * 7.686e-3
F_WHEEL = 103e3


def band_to_dense(ab):
    """Lower band form ab[d, j] = A[j + d, j] -> dense symmetric matrix."""
    n = ab.shape[1]
    A = np.zeros((n, n))
    for d in range(ab.shape[0]):
        j = np.arange(n - d)
        A[j + d, j] = ab[d, j]
        A[j, j + d] = ab[d, j]
    return A


def dense_to_band(A, b):
    n = A.shape[0]
    ab = np.zeros((b + 1, n))
    for d in range(b + 1):
        j = np.arange(n - d)
        ab[d, j] = A[j + d, j]
    return ab


def random_spd_band(n, b, rng):
    """Random symmetric positive definite matrix with half-bandwidth b (strictly diagonally dominant)."""
    A = np.zeros((n, n))
    for d in range(1, b + 1):
        v = rng.uniform(-1.0, 1.0, n - d)
        j = np.arange(n - d)
        A[j + d, j] = v
        A[j, j + d] = v
    A[np.arange(n), np.arange(n)] = np.abs(A).sum(axis=1) + rng.uniform(0.1, 2.0, n)
    return A


# =========================================================================== element matrices
def test_element_stiffness_hand_values():
    K = element_stiffness(EI, L)
    a, b, c, d = 12 * EI / L**3, 6 * EI / L**2, 4 * EI / L, 2 * EI / L
    expected = np.array([[a, b, -a, b],
                         [b, c, -b, d],
                         [-a, -b, a, -b],
                         [b, d, -b, c]])
    np.testing.assert_allclose(K, expected, rtol=1e-14)
    np.testing.assert_allclose(K, K.T, rtol=0, atol=0)


def test_element_mass_hand_values():
    M = element_mass(RHOA, L)
    f = RHOA * L / 420.0
    expected = f * np.array([[156, 22 * L, 54, -13 * L],
                             [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                             [54, 13 * L, 156, -22 * L],
                             [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    np.testing.assert_allclose(M, expected, rtol=1e-14)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=0)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_mass_matrix_rigid_body_kinetic_energy():
    M = element_mass(RHOA, L)
    translation = np.array([1.0, 0.0, 1.0, 0.0])       # w = 1 everywhere
    rotation = np.array([0.0, 1.0, L, 1.0])            # w = x about node i, theta = 1
    # t^T M t = integral of rho A w^2 over the element
    assert translation @ M @ translation == pytest.approx(RHOA * L, rel=1e-13)
    assert rotation @ M @ rotation == pytest.approx(RHOA * L**3 / 3.0, rel=1e-13)
    assert translation @ M @ rotation == pytest.approx(RHOA * L**2 / 2.0, rel=1e-13)
    # rigid translation: the nodal inertia forces sum to the element mass
    assert (M @ translation)[[0, 2]].sum() == pytest.approx(RHOA * L, rel=1e-13)


def test_stiffness_annihilates_rigid_body_modes():
    K = element_stiffness(EI, L)
    scale = np.abs(K).max()
    for mode in ([1.0, 0.0, 1.0, 0.0], [0.0, 1.0, L, 1.0]):
        assert np.abs(K @ np.array(mode)).max() < 1e-12 * scale
    # rank 2: exactly two zero eigenvalues, the rest positive
    ev = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(ev) < 1e-10 * scale) == 2
    assert np.sum(ev > 1e-10 * scale) == 2


def test_element_self_weight():
    f = element_self_weight(RHOA, L)
    np.testing.assert_allclose(f, RHOA * G * L * np.array([0.5, L / 12, 0.5, -L / 12]), rtol=1e-14)
    assert f[0] + f[2] == pytest.approx(RHOA * G * L, rel=1e-14)
    assert f[1] + f[3] == pytest.approx(0.0, abs=1e-12)
    # consistent load = integral of q N(x): check against numerical quadrature of the shape functions
    xi = np.linspace(0.0, 1.0, 20001)
    quad = RHOA * G * L * np.trapezoid(hermite(xi, L), xi, axis=1)
    np.testing.assert_allclose(f, quad, rtol=1e-7)


def test_global_self_weight_load():
    n = 7
    rail = rv.Rail.uic60()
    f = self_weight_load(n, rail, L)
    assert f.shape == (2 * n,)
    assert f[0::2].sum() == pytest.approx(rail.mass_per_length * G * (n - 1) * L, rel=1e-13)
    # interior nodes carry a full bay, end nodes half; moments cancel inside
    np.testing.assert_allclose(f[2:-2:2], rail.mass_per_length * G * L, rtol=1e-13)
    assert f[0] == pytest.approx(0.5 * rail.mass_per_length * G * L, rel=1e-13)
    np.testing.assert_allclose(f[3:-2:2], 0.0, atol=1e-10)


def test_hermite_shape_functions():
    xi = np.linspace(0.0, 1.0, 11)
    N = hermite(xi, L)
    assert N.shape == (4, 11)
    np.testing.assert_allclose(N[0] + N[2], 1.0, atol=1e-15)                   # partition of unity
    np.testing.assert_allclose(hermite(0.0, L), [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(hermite(1.0, L), [0, 0, 1, 0], atol=1e-15)
    # reproduces a linear function w = a + b x from nodal (w, theta = dw/dx)
    a, b = 1.3e-3, -2.1e-3
    nodal = np.array([a, b, a + b * L, b])
    np.testing.assert_allclose(nodal @ N, a + b * xi * L, rtol=1e-13, atol=1e-18)
    # ... and a cubic exactly
    c = np.array([0.4, -1.1, 2.3, 0.7])
    w = lambda x: c[0] + c[1] * x + c[2] * x**2 + c[3] * x**3
    dw = lambda x: c[1] + 2 * c[2] * x + 3 * c[3] * x**2
    nodal = np.array([w(0.0), dw(0.0), w(L), dw(L)])
    np.testing.assert_allclose(nodal @ N, w(xi * L), rtol=1e-13)


def test_assembly_matches_independent_dense_assembly():
    rng = np.random.default_rng(0)
    n = 6
    rail = rv.Rail(p=0.7, q=3e-4)
    k = rng.uniform(1e7, 1e8, n)
    c = rng.uniform(1e4, 1e5, n)
    K, M, C = assemble(k, c, rail, L)
    assert K.shape == M.shape == C.shape == (BANDWIDTH + 1, 2 * n)

    EIr, m = rail.E * rail.I, rail.density * rail.A
    ke = EIr / L**3 * np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                                [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L**2, -6 * L, 4 * L**2]])
    me = m * L / 420 * np.array([[156, 22 * L, 54, -13 * L], [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                                 [54, 13 * L, 156, -22 * L], [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    Kr = np.zeros((2 * n, 2 * n))
    Md = np.zeros((2 * n, 2 * n))
    for e in range(n - 1):
        idx = np.arange(2 * e, 2 * e + 4)
        Kr[np.ix_(idx, idx)] += ke
        Md[np.ix_(idx, idx)] += me
    Kd = Kr.copy()
    Kd[0::2, 0::2] += np.diag(k)
    Cd = rail.p * Md + rail.q * Kr
    Cd[0::2, 0::2] += np.diag(c)

    for band, dense in ((K, Kd), (M, Md), (C, Cd)):
        np.testing.assert_allclose(band_to_dense(band), dense, rtol=1e-13, atol=1e-9 * np.abs(dense).max() * 1e-4)
    # the dense assembly has half-bandwidth 3: nothing is lost by the band form
    i, j = np.nonzero(Kd)
    assert np.abs(i - j).max() == BANDWIDTH


# =========================================================================== presets
def test_rail_presets_table3():
    u = rv.Rail.uic60()
    assert (u.E, u.I, u.A, u.density) == (2.1e11, 3.055e-5, 7.686e-3, 7850.0)
    assert (u.p, u.q) == (0.5, 2e-4)
    assert u.EI == pytest.approx(2.1e11 * 3.055e-5)
    assert u.mass_per_length == pytest.approx(60.335, rel=1e-4)        # 60.3 kg/m: a 60E1 rail
    a, b = rv.Rail.rail_a(), rv.Rail.rail_b()
    assert a.I == pytest.approx(0.73 * u.I, rel=1e-14) and a.A == pytest.approx(6.98e-3)
    assert b.I == pytest.approx(1.27 * u.I, rel=1e-14) and b.A == u.A
    assert a.E == b.E == u.E and a.density == b.density == u.density


def test_vehicle_presets_tables_1_and_4():
    loc = rv.Vehicle.locomotive()
    assert (loc.car_body_mass, loc.bogie_mass, loc.wheel_mass) == (6156.0, 3079.75, 1264.0)
    assert (loc.primary_stiffness, loc.primary_damping) == (1.1e6, 6e4)
    assert (loc.secondary_stiffness, loc.secondary_damping) == (6.8e5, 3e4)
    assert loc.static_wheel_load == pytest.approx(103.0e3, rel=1e-4)
    a, b = rv.Vehicle.vehicle_a(), rv.Vehicle.vehicle_b()
    assert (a.bogie_mass, a.wheel_mass) == (3579.75, 764.0)
    assert (b.bogie_mass, b.wheel_mass) == (2579.75, 1764.0)
    for v in (a, b):
        assert v.car_body_mass == loc.car_body_mass
        assert v.total_mass == pytest.approx(loc.total_mass, rel=1e-15)
        assert v.static_wheel_load == pytest.approx(103.0e3, rel=1e-4)
        assert (v.primary_stiffness, v.secondary_stiffness) == (loc.primary_stiffness, loc.secondary_stiffness)


def test_vehicle_static_offsets_are_equilibrium():
    v = rv.Vehicle.locomotive()
    m, c, k = v.matrices()
    z = v.static_offsets()
    P = v.static_wheel_load
    # K z = gravity - P e_w  (z relative to the wheel; the wheel row balances P)
    np.testing.assert_allclose(k @ z, v.gravity_load() - np.array([0.0, 0.0, P]), atol=1e-8 * P)


# =========================================================================== static solver
@pytest.mark.parametrize("k", [21.4e6, 64.7e6])
def test_static_deflection_vs_winkler_beam(k):
    track = rv.Track(stiffness=np.full(120, k))
    w = rv.static_deflection(track, F_WHEEL)
    u, beta = winkler_parameters(k, L, track.rail.EI)
    w0 = F_WHEEL * beta / (2.0 * u)
    np.testing.assert_allclose(w, w0, rtol=0.03)
    # the padding continues the track: the end sleepers are not special on a uniform track
    assert np.ptp(w) < 1e-12 * w0
    # MODEL.md section 4: about 1.55 mm with USP, about 0.68 mm without
    assert w.mean() == pytest.approx(1.55e-3 if k < 3e7 else 0.68e-3, rel=0.02)


def _scattered(n, kmean, scatter, seed, h_std=0.0):
    rng = np.random.default_rng(seed)
    k = kmean * (1.0 + scatter * rng.uniform(-1.0, 1.0, n))
    h = h_std * rng.standard_normal(n)
    return k, h


@pytest.mark.parametrize("case", ["usp", "no_usp", "scatter30"])
def test_static_deflection_vs_flexibility_method(case):
    if case == "scatter30":
        k, _ = _scattered(40, 40e6, 0.3, seed=1)
    else:
        k = np.full(40, 21.4e6 if case == "usp" else 64.7e6)
    rail = rv.Rail.uic60()
    w = rv.static_deflection(rv.Track(stiffness=k), F_WHEEL)
    for j in (0, 1, 13, 26, 38, 39):
        ref = flexibility_static(k, L, rail.E, rail.I, F_WHEEL, j)[j]
        assert w[j] == pytest.approx(ref, rel=1e-3)


def test_static_solutions_vs_brute_force_reference():
    k, h = _scattered(45, 40e6, 0.3, seed=2, h_std=1.5e-3)
    track = rv.Track(stiffness=k, height=h)
    rail = track.rail
    d_ref, z_ref = reference_static(k, h, L, rail.E, rail.I, rail.A, rail.density, F_WHEEL)
    np.testing.assert_allclose(rv.static_deflection(track, F_WHEEL), d_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rv.loaded_geometry(track, F_WHEEL), z_ref, rtol=0, atol=1e-9)


def test_static_deflection_properties():
    k, h = _scattered(30, 40e6, 0.3, seed=3, h_std=1e-3)
    t0 = rv.Track(stiffness=k)
    th = rv.Track(stiffness=k, height=h)
    w = rv.static_deflection(t0, F_WHEEL)
    # relative to the unloaded track: independent of the heights, linear in the load
    np.testing.assert_allclose(rv.static_deflection(th, F_WHEEL), w, rtol=1e-12)
    np.testing.assert_allclose(rv.static_deflection(t0, 2 * F_WHEEL), 2 * w, rtol=1e-12)
    # a uniform lift of the supports lifts the loaded geometry by the same amount
    z = rv.loaded_geometry(th, F_WHEEL)
    np.testing.assert_allclose(rv.loaded_geometry(th.with_height(h + 2e-3), F_WHEEL), z + 2e-3,
                               rtol=0, atol=1e-12)
    # softer support -> larger deflection
    assert np.all(rv.static_deflection(rv.Track(stiffness=0.5 * k), F_WHEEL) > w)


# =========================================================================== banded kernels
@pytest.mark.parametrize("B", [3, 7, 39])
def test_selected_inverse_vs_numpy_inv(B):
    rng = np.random.default_rng(10 + B)
    n, b = 40, 3
    A = random_spd_band(n, b, rng)
    ab = dense_to_band(A, b)
    Lf, D = banded.ldl_factor(ab)
    Lfull = np.eye(n) + band_to_dense(Lf) * np.tri(n, k=-1)
    np.testing.assert_allclose(Lfull @ np.diag(D) @ Lfull.T, A, rtol=0, atol=1e-12 * np.abs(A).max())
    Z = banded.selected_inverse(Lf, D, B)
    Ainv = np.linalg.inv(A)
    assert Z.shape == (B + 1, n)
    for d in range(B + 1):
        j = np.arange(n - d)
        np.testing.assert_allclose(Z[d, j], Ainv[j + d, j], rtol=0, atol=1e-12 * np.abs(Ainv).max())


def test_ldl_factor_rejects_indefinite_matrix():
    A = random_spd_band(10, 3, np.random.default_rng(5))
    A[4, 4] = -1.0
    with pytest.raises(ValueError, match="not positive definite"):
        banded.ldl_factor(dense_to_band(A, 3))


# =========================================================================== input checks
def test_nan_stiffness_names_the_index():
    with pytest.raises(ValueError, match=r"stiffness\[2\]"):
        rv.Track(stiffness=[4e7, 4e7, np.nan, 4e7])
    with pytest.raises(ValueError, match=r"stiffness\[1\]"):
        rv.Track(stiffness=[4e7, np.inf, 4e7])


def test_zero_or_negative_stiffness_rejected():
    with pytest.raises(ValueError, match=r"stiffness\[1\] = .*0\.0.*must be > 0"):
        rv.Track(stiffness=[4e7, 0.0, 4e7])
    with pytest.raises(ValueError, match=r"stiffness\[0\]"):
        rv.Track(stiffness=[-4e7, 4e7, 4e7])


def test_damping_and_height_length_mismatch():
    with pytest.raises(ValueError, match=r"damping has 2 values but 3"):
        rv.Track(stiffness=np.full(3, 4e7), damping=[5e4, 5e4])
    with pytest.raises(ValueError, match=r"height has 4 values but 3"):
        rv.Track(stiffness=np.full(3, 4e7), height=np.zeros(4))
    with pytest.raises(ValueError, match=r"damping\[1\]"):
        rv.Track(stiffness=np.full(3, 4e7), damping=[5e4, -1.0, 5e4])
    with pytest.raises(ValueError, match=r"height\[0\]"):
        rv.Track(stiffness=np.full(3, 4e7), height=[np.nan, 0.0, 0.0])


def test_other_bad_inputs():
    with pytest.raises(ValueError, match="at least 2 sleepers"):
        rv.Track(stiffness=[4e7])
    with pytest.raises(ValueError, match="1-D"):
        rv.Track(stiffness=np.full((2, 3), 4e7))
    with pytest.raises(ValueError, match="spacing"):
        rv.Track(stiffness=np.full(3, 4e7), spacing=0.0)
    with pytest.raises(TypeError, match="Rail"):
        rv.Track(stiffness=np.full(3, 4e7), rail="UIC60")
    with pytest.raises(ValueError, match=r"Rail\.E"):
        rv.Rail(E=-1.0)
    with pytest.raises(ValueError, match=r"Rail\.q"):
        rv.Rail(q=np.nan)
    with pytest.raises(ValueError, match=r"Vehicle\.wheel_mass"):
        rv.Vehicle(wheel_mass=0.0)
    track = rv.Track(stiffness=np.full(5, 4e7))
    for f in (rv.static_deflection, rv.loaded_geometry):
        with pytest.raises(ValueError, match="load"):
            f(track, 0.0)


def test_track_arrays_are_read_only_copies():
    k = np.full(5, 4e7)
    track = rv.Track(stiffness=k, height=0.001)
    k[0] = 1.0
    assert track.stiffness[0] == 4e7
    assert track.height.shape == (5,) and np.all(track.height == 0.001)
    assert track.damping.shape == (5,) and np.all(track.damping == 5e4)
    with pytest.raises(ValueError):
        track.stiffness[1] = 0.0
    np.testing.assert_allclose(track.positions, 0.6 * np.arange(5))
    assert track.length == pytest.approx(2.4)
