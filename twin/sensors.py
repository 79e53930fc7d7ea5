"""Kinematics of points carried by the reaction mass: virtual sensors, table, specimen.

A point at ``p(t)`` in the reaction-mass frame (fixed for a sensor, ``p0 + (Q4, 0)`` for a point
riding the slide: the table's, a specimen's, `riding_point_kinematics`) is at ``r = Q + R p`` in the world, and, with ``S`` the quarter turn,

    r'  = Q' + Q3' S R p + R p'
    r'' = Q'' + Q3'' S R p - Q3'^2 R p + 2 Q3' S R p' + R p''     (cf. the paper's Eq. (12)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .coordinates import SLIDE_INDEX

__all__ = ["SensorHistory", "moment_about", "point_kinematics", "riding_point_kinematics", "sensor_histories"]


@dataclass(frozen=True)
class SensorHistory:
    """World-frame motion of one point (time on axis 0; columns horizontal x, vertical y).

    velocity : ndarray (n_times x 2) [m/s]; acceleration : ndarray (n_times x 2) [m/s^2].
    """

    velocity: np.ndarray
    acceleration: np.ndarray


def point_kinematics(q, qd, qdd, p, pd=0.0, pdd=0.0):
    """Position [m], velocity [m/s], acceleration [m/s^2] (each n_times x 2) of a point.

    ``q, qd, qdd`` are (n_times x 4) histories; ``p`` is the point in the reaction-mass frame
    [m] (2,) or (n_times x 2), ``pd, pdd`` its rates in that frame. The leading axes broadcast:
    ``q[:, None]`` (n_times x 1 x 4) with points ``p`` (n_points x 2) gives n_times x n_points x 2.
    """
    q, qd, qdd = (np.atleast_2d(a) for a in (q, qd, qdd))
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])

    def rotate(v):
        v = np.asarray(v, dtype=float)
        return _pair(c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1])

    def quarter(v):
        return _pair(-v[..., 1], v[..., 0])

    Rp = rotate(p)
    SRp = quarter(Rp)
    w, wd = qd[..., 2:3], qdd[..., 2:3]
    position = q[..., :2] + Rp
    velocity = qd[..., :2] + w * SRp
    acceleration = qdd[..., :2] + wd * SRp - w * w * Rp
    if not (np.isscalar(pd) and pd == 0 and np.isscalar(pdd) and pdd == 0):  # a point moving in the frame
        Rpd = rotate(pd)
        velocity = velocity + Rpd
        acceleration = acceleration + 2 * w * quarter(Rpd) + rotate(pdd)
    return position, velocity, acceleration


def _pair(x, y) -> np.ndarray:
    """(..., 2) from the components ``x`` and ``y`` (arrays of one shape); np.stack's work without
    its overhead (the estimator calls this per sample)."""
    out = np.empty(x.shape + (2,))
    out[..., 0] = x
    out[..., 1] = y
    return out


def riding_point_kinematics(q, qd, qdd, p, pd=0.0, pdd=0.0):
    """`point_kinematics` of a point riding the slide: at ``p + (Q4, 0)`` in the reaction-mass
    frame, ``p`` [m] (2,) or (n_times x 2) its place at Q4 = 0 (a table's point, a specimen's),
    ``pd, pdd`` its own rates in the table's frame (a storey's sway); the slide's rates add to
    theirs."""
    q, qd, qdd = (np.atleast_2d(a) for a in (q, qd, qdd))

    def along(x):
        return np.column_stack([x[:, SLIDE_INDEX], np.zeros(x.shape[0])])

    return point_kinematics(q, qd, qdd, along(q) + p, along(qd) + pd, along(qdd) + pdd)


def moment_about(arm, mass, inertia, acceleration, angular_acceleration, gravity) -> np.ndarray:
    """Moment [N m] (n_times,), counter-clockwise, that must act on a rigid body about a point
    to move it as it moves: ``I alpha + arm x m (a + g y)``.

    ``arm`` (n_times x 2): from the point to the body's centre of mass, world frame [m]; mass
    [kg]; inertia about the centre of mass [kg m^2]; ``acceleration`` (n_times x 2) of the
    centre of mass, world frame [m/s^2]; ``angular_acceleration`` (n_times,) [rad/s^2];
    gravity [m/s^2] along -y.
    """
    fx = mass * acceleration[:, 0]
    fy = mass * (acceleration[:, 1] + gravity)
    return inertia * angular_acceleration + arm[:, 0] * fy - arm[:, 1] * fx


def sensor_histories(facility, q, qd, qdd) -> dict:
    """`SensorHistory` of every sensor of ``facility`` for the histories ``q, qd, qdd``."""
    histories = {}
    for name, sensor in facility.sensors.items():
        _, v, a = point_kinematics(q, qd, qdd, sensor.position)
        histories[name] = SensorHistory(v, a)
    return histories
