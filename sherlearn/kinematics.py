r"""SHER kinematics by the product of exponentials (paper Eq. 1-5).

Twists are ordered :math:`\xi = (v, \omega)` as in Murray, Li and Sastry, which is also the
order of the action contract (vx, vy, vz, wx, wy, wz). Everything is in SI units.

.. math::
    g_{SB}(\Theta) = e^{\hat\xi_1\theta_1}\cdots e^{\hat\xi_5\theta_5} g_{SB}(0)   \quad (1)

    V^b_{SB} = J_{SB}(\Theta)\dot\Theta, \quad
    \xi_i^\dagger = \mathrm{Ad}^{-1}_{e^{\hat\xi_i\theta_i}\cdots e^{\hat\xi_5\theta_5} g_{SB}(0)}\xi_i
    \quad (3)-(4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sherlearn.params import SherParams

Array = NDArray[np.float64]


def hat(w: Array) -> Array:
    """3-vector to its skew-symmetric matrix, so that ``hat(w) @ x == cross(w, x)``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rotation(axis: Array, angle: float) -> Array:
    """Rodrigues' formula for a unit axis."""
    k = hat(axis)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def adjoint(g: Array) -> Array:
    r"""Eq. (5): :math:`\mathrm{Ad}_g = [[R, \hat p R], [0, R]]` for twists ordered (v, w)."""
    r, p = g[:3, :3], g[:3, 3]
    ad = np.zeros((6, 6))
    ad[:3, :3] = r
    ad[:3, 3:] = hat(p) @ r
    ad[3:, 3:] = r
    return ad


def adjoint_inv(g: Array) -> Array:
    r""":math:`\mathrm{Ad}_g^{-1} = \mathrm{Ad}_{g^{-1}} = [[R^T, -R^T\hat p], [0, R^T]]`."""
    r, p = g[:3, :3], g[:3, 3]
    rt = r.T
    ad = np.zeros((6, 6))
    ad[:3, :3] = rt
    ad[:3, 3:] = -rt @ hat(p)
    ad[3:, 3:] = rt
    return ad


def twist_exp(xi: Array, theta: float) -> Array:
    """Exponential of a unit twist (v, w) times theta: a prismatic twist has w = 0."""
    g = np.eye(4)
    v, w = xi[:3], xi[3:]
    if not w.any():
        g[:3, 3] = v * theta
        return g
    r = rotation(w, theta)
    g[:3, :3] = r
    g[:3, 3] = (np.eye(3) - r) @ np.cross(w, v) + np.outer(w, w) @ v * theta
    return g


def _closed_jacobian(yaw: float, pitch_total: float, length: float) -> Array:
    ca, sa = math.cos(yaw), math.sin(yaw)
    cc, sc = math.cos(pitch_total), math.sin(pitch_total)
    # R = Rz(yaw) Ry(pitch_total); prismatic columns are the rows of R (R^T e_i)
    return np.array([
        [ca * cc, sa * cc, -sc, 0.0, length],
        [-sa, ca, 0.0, length * sc, 0.0],
        [ca * sc, sa * sc, cc, 0.0, 0.0],
        [0.0, 0.0, 0.0, -sc, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, cc, 0.0],
    ])


@dataclass(frozen=True)
class SherKinematics:
    """Eq. (1)-(5) for one SHER, built from :class:`~sherlearn.params.SherParams`.

    Attributes:
        twists: (5, 6) unit joint twists in {S} at home, Eq. (2).
        home: (4, 4) g_SB(0), the tool-tip frame {B} at Theta = 0.
    """

    twists: Array
    home: Array
    tool_length: float
    pitch_offset: float

    @classmethod
    def from_params(cls, p: SherParams) -> SherKinematics:
        pivot = np.asarray(p.pivot_m, dtype=float)
        ex, ey, ez = np.eye(3)
        xis = np.zeros((5, 6))
        xis[0, :3], xis[1, :3], xis[2, :3] = ex, ey, ez  # prismatic X, Y, Z: (v_i, 0)
        for i, w in ((3, ez), (4, ey)):  # yaw about z_S, pitch about y_S, through the pivot
            xis[i, :3] = -np.cross(w, pivot)
            xis[i, 3:] = w
        home = np.eye(4)
        home[:3, :3] = rotation(ey, math.pi + p.tool_tilt_rad)  # z_B = (-sin b, 0, -cos b)
        home[:3, 3] = pivot + p.tool_length_m * home[:3, 2]
        return cls(twists=xis, home=home, tool_length=p.tool_length_m,
                   pitch_offset=math.pi + p.tool_tilt_rad)

    def forward(self, q: Array) -> Array:
        """Eq. (1): g_SB(q), a (4, 4) homogeneous transform of {B} in {S}."""
        g = np.eye(4)
        for xi, th in zip(self.twists, q, strict=True):
            g = g @ twist_exp(xi, float(th))
        return g @ self.home

    def body_jacobian(self, q: Array) -> Array:
        """Eq. (4): the (6, 5) body Jacobian J_SB(q), V^b = J_SB q_dot, rows (v, w) in {B}."""
        return self.forward_and_jacobian(q)[1]

    def body_jacobian_closed_form(self, q: Array) -> Array:
        r"""The same J_SB(q) as :meth:`body_jacobian`, in closed form for SHER's structure.

        With yaw and pitch through one pivot, :math:`R = R_z(\theta_4) R_y(\theta_5 + \pi +
        \beta)` and the tip at :math:`L z_B` from the pivot, the columns are
        :math:`R^T e_i` (prismatic), :math:`(0, L s, 0, -s, 0, c)` (yaw) and
        :math:`(L, 0, 0, 0, 1, 0)` (pitch), with :math:`c, s = \cos, \sin(\theta_5+\pi+\beta)`.
        The tests check it against the PoE form and MuJoCo's ``mj_jacSite``; the safety layer
        uses it because it costs a few microseconds instead of ~100.
        """
        return _closed_jacobian(float(q[3]), float(q[4]) + self.pitch_offset, self.tool_length)

    def forward_and_jacobian(self, q: Array) -> tuple[Array, Array]:
        """g_SB(q) and J_SB(q) at once: Eq. (4) builds the products e^{xi_i th_i}...g_SB(0)
        from the last joint back, and the last of them is Eq. (1)'s g_SB itself."""
        jac = np.empty((6, 5))
        tail = self.home.copy()
        for i in range(4, -1, -1):
            tail = twist_exp(self.twists[i], float(q[i])) @ tail
            jac[:, i] = adjoint_inv(tail) @ self.twists[i]
        return tail, jac
