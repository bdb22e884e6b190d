"""Nonlinear Hertz wheel-rail contact with loss of contact (docs/theory.md "Wheel-rail contact";
Kumar et al. 2021, eqs. 17-18)."""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._plausible import check as check_plausible
from ._validate import check_positive


def hertz_coefficient(wheel_radius: float) -> float:
    """Contact deflection coefficient ``G = 4.57e-8 R^-0.149`` [m / N^(2/3)] (new conical tread).

    Parameters
    ----------
    wheel_radius : float
        Wheel radius ``R`` [m].

    Returns
    -------
    float
        ``G`` [m / N^(2/3)].

    References
    ----------
    .. [1] docs/theory.md, "Wheel-rail contact".
    .. [2] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE Part F
       (2021), DOI 10.1177/09544097211024803, eq. (18).
    """
    check_plausible("wheel_radius", "wheel_radius", check_positive("wheel_radius", wheel_radius))
    return 4.57e-8 * wheel_radius ** (-0.149)


def contact_period(wheel_mass: float, wheel_radius: float, wheel_load: float) -> tuple[float, float]:
    """Period of a wheel on the linearised Hertz contact spring, and that spring's stiffness.

    ``P = (delta / G)^1.5`` linearised at the static wheel load ``P0``:
    ``k_H = dP/d(delta) = 1.5 P0^(1/3) / G``, period ``T = 2 pi sqrt(m_w / k_H)``. A time step
    resolves the contact dynamics when ``dt <= T / 20``.

    Parameters
    ----------
    wheel_mass : float
        Unsprung mass ``m_w`` on the contact [kg].
    wheel_radius : float
        Wheel radius ``R`` [m] (:func:`hertz_coefficient`).
    wheel_load : float
        Static wheel load ``P0`` [N].

    Returns
    -------
    period : float
        ``T`` [s].
    k_H : float
        Linearised contact stiffness [N/m].

    References
    ----------
    .. [1] docs/theory.md, "Wheel-rail contact".
    .. [2] K. L. Johnson, Contact Mechanics, Cambridge University Press, 1985, ch. 4.
    """
    k_h = 1.5 * wheel_load ** (1.0 / 3.0) / hertz_coefficient(wheel_radius)
    return 2.0 * math.pi * math.sqrt(wheel_mass / k_h), k_h


def shortest_contact_period(vehicle) -> tuple:
    """The wheel of a vehicle with the shortest :func:`contact_period`.

    Parameters
    ----------
    vehicle : railvti.Vehicle, railvti.Car or railvti.Train
        A 1/8 car (its one wheel), a car or a train (each car's wheel mass and radius at its
        largest static wheel load).

    Returns
    -------
    (period, k_H) : (float, float)
        As :func:`contact_period` [s], [N/m].
    (wheel_mass, wheel_radius, wheel_load) : (float, float, float)
        That wheel [kg], [m], [N].

    References
    ----------
    .. [1] docs/theory.md, "Wheel-rail contact".
    """
    from .vehicle import Train, Vehicle

    if isinstance(vehicle, Vehicle):
        wheels = [(vehicle.wheel_mass, vehicle.wheel_radius, vehicle.static_wheel_load)]
    else:
        wheels = [(c.wheel_mass, c.wheel_radius, float(np.max(c.static_wheel_loads)))
                  for c in (vehicle.cars if isinstance(vehicle, Train) else (vehicle,))]
    return min(((contact_period(*w), w) for w in wheels), key=lambda pw: pw[0][0])


def hertz_force(indentation, G: float):
    """Contact force ``P = (delta / G)^(3/2)`` for ``delta > 0`` and exactly 0 otherwise [N].

    Parameters
    ----------
    indentation : array_like
        ``delta = z_w - w_r + r`` [m]: wheel displacement minus rail deflection under the wheel
        plus the rail-surface roughness (positive up), all displacements positive down.
    G : float
        Contact coefficient [m / N^(2/3)], see :func:`hertz_coefficient`.

    Returns
    -------
    ndarray
        Contact force [N], >= 0.

    References
    ----------
    .. [1] docs/theory.md, "Wheel-rail contact"; Kumar et al. (2021), DOI
       10.1177/09544097211024803, eq. (17) (the paper in full at :func:`hertz_coefficient`).
    """
    d = np.asarray(indentation, float)
    return np.where(d > 0, (np.maximum(d, 0.0) / G) ** 1.5, 0.0)


@nb.njit(cache=True, nogil=True, inline="always")
def solve_condensed(delta_free, compliance, G, t_guess):
    """Contact force of one coupled Newmark step, exactly.

    Within a step both subsystems are linear, so the indentation is ``delta = delta_free - f P``
    with ``f > 0`` the combined compliance of wheel and rail. With ``t = sqrt(delta / G)`` the
    Hertz law is ``P = t^3`` and the step's equation ``phi(t) = G t^2 + f t^3 - delta_free = 0``
    is a cubic, increasing and convex for ``t > 0``, so Newton converges from any ``t > 0``: from
    the left its first step lands right of the root, and from the right it converges
    monotonically, without any fractional power. Started from a prediction of ``t`` (the kernel
    extrapolates the previous two steps) it takes two iterations. Its error after a step ``s`` is
    at most ``(phi'' / 2 phi') s^2 <= s^2 / t``, so stopping at ``|s| <= 1e-7 t`` leaves a
    relative error below 1e-14. Returns ``(P, t)``; ``P = 0`` when ``delta_free <= 0`` (the
    wheel is off the rail even unloaded).
    """
    if delta_free <= 0.0:
        return 0.0, 0.0
    t = t_guess
    if t <= 0.0:
        t = np.sqrt(delta_free / G)
    for _ in range(100):
        phi = (G + compliance * t) * t * t - delta_free
        step = phi / ((2.0 * G + 3.0 * compliance * t) * t)
        t -= step
        if abs(step) <= 1e-7 * t:
            break
    return t * t * t, t
