"""The simulator's per-tick arithmetic outside MuJoCo, compiled (numba).

Two calls per control tick, on MuJoCo's own ``mjData`` arrays (no copies):

- :func:`contacts`: the retina and pin penetration springs of ``SimPair`` (see the module
  docstring of :mod:`sherlearn.robot.sim.pair`), written to ``xfrc_applied`` for the next tick;
- :func:`sensors`: both tools' readings, with :func:`tool_frame` (the tool-tip pose in each
  robot's base frame) and :func:`fbg` (the FBG measurement model: bias, averaged noise,
  resolution), and the surgical plant's total sclera force;
- :func:`port_forces` (surgical plant only, once per physics step): the stiffening,
  depth-dependent, viscoelastic lateral force of each port and the shaft's Dahl friction
  (``PortParams``), in ``qfrc_applied``.

They were ~60 small numpy calls per tick in Python, more time than ten physics steps' worth of
their own arithmetic; ``tests/test_sim_kernel.py`` pins them to the plain numpy formulas.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


@numba.njit(cache=True)
def contacts(site_xpos: Array, xipos: Array, xfrc: Array, tip_sites: IntArray,
             tool_bodies: IntArray, pin_sites: IntArray, eye_body: int, stiffness: float,
             reach: float, retina_radius: float, pin_radius: float, tip_force: Array,
             pin_pen: Array) -> float:
    """Penetration springs: tip_force (2, 3) world forces on the tools, pin_pen (n_pins,) for the
    right tool (arm 0); the right tool's retina penetration is returned. Only arm 0 (right, the
    task's tool) can touch the pins."""
    xfrc[:, :] = 0.0
    tx = ty = tz = 0.0  # torque on the eye
    retina_pen = 0.0
    for arm in range(tip_sites.shape[0]):
        px, py, pz = (site_xpos[tip_sites[arm], 0], site_xpos[tip_sites[arm], 1],
                      site_xpos[tip_sites[arm], 2])
        fx = fy = fz = 0.0
        dist = math.sqrt(px * px + py * py + pz * pz)
        pen = dist + reach - retina_radius
        if pen > 0.0:
            s = stiffness * pen / dist
            fx, fy, fz = fx - s * px, fy - s * py, fz - s * pz
            if arm == 0:
                retina_pen = pen
        if arm == 0:
            for k in range(pin_sites.shape[0]):
                ox = px - site_xpos[pin_sites[k], 0]
                oy = py - site_xpos[pin_sites[k], 1]
                oz = pz - site_xpos[pin_sites[k], 2]
                dn = math.sqrt(ox * ox + oy * oy + oz * oz)
                ppen = pin_radius + reach - dn
                if ppen > 0.0:
                    s = stiffness * ppen / max(dn, 1e-9)
                    fx, fy, fz = fx + s * ox, fy + s * oy, fz + s * oz
                pin_pen[k] = max(ppen, 0.0)
        tip_force[arm, 0], tip_force[arm, 1], tip_force[arm, 2] = fx, fy, fz
        if fx != 0.0 or fy != 0.0 or fz != 0.0:
            b = tool_bodies[arm]
            rx, ry, rz = px - xipos[b, 0], py - xipos[b, 1], pz - xipos[b, 2]
            xfrc[b, 0], xfrc[b, 1], xfrc[b, 2] = fx, fy, fz
            xfrc[b, 3] = ry * fz - rz * fy
            xfrc[b, 4] = rz * fx - rx * fz
            xfrc[b, 5] = rx * fy - ry * fx
            tx -= py * fz - pz * fy
            ty -= pz * fx - px * fz
            tz -= px * fy - py * fx
    xfrc[eye_body, 3], xfrc[eye_body, 4], xfrc[eye_body, 5] = tx, ty, tz
    return retina_pen


@numba.njit(cache=True)
def port_forces(qpos: Array, qfrc_applied: Array, port_q: IntArray, port_d: IntArray,
                ins_q: IntArray, ins_d: IntArray, k: Array, state: Array, force: Array) -> None:
    """The surgical port's forces for the next physics step (``PortParams``), per arm: the
    lateral elastic + viscoelastic force on the two lateral slides and the Dahl friction on the
    insertion slide, written to qfrc_applied and to ``force`` (n_arms, 3: lateral x, y, axial).
    The friction is LuGre's without its damping terms: the bristle deflection z saturates at
    z_0 g(v) / F_c with the Stribeck curve g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2), so a slow
    start after a reversal breaks away near F_s and then slides at F_c.

    ``k`` = (k_base, k_depth, x_s, relax_ratio, exp(-dt / tau), F_c, z_0, F_s, v_s, dt);
    ``state`` (n_arms, 6) = previous lateral x, y, Maxwell force x, y, previous depth, Dahl
    deflection. Damping is MuJoCo's own (dof_damping)."""
    for arm in range(port_q.shape[0]):
        q0 = port_q[arm]
        x0, x1, s = qpos[q0], qpos[q0 + 1], qpos[ins_q[arm]]
        kd = k[0] + k[1] * max(s, 0.0)
        r2 = (x0 * x0 + x1 * x1) / (k[2] * k[2])
        km = k[3] * kd
        state[arm, 2] = k[4] * state[arm, 2] - km * (x0 - state[arm, 0])
        state[arm, 3] = k[4] * state[arm, 3] - km * (x1 - state[arm, 1])
        state[arm, 0], state[arm, 1] = x0, x1
        ds = s - state[arm, 4]  # dz = ds (1 - sign(ds) z / z_ss(v)), |z| <= z_ss(v)
        u = ds / (k[8] * k[9])
        z_ss = k[6] * (1.0 + (k[7] / k[5] - 1.0) * math.exp(-u * u))
        z = state[arm, 5] + ds - abs(ds) * state[arm, 5] / z_ss
        z = min(max(z, -z_ss), z_ss)
        state[arm, 4], state[arm, 5] = s, z
        force[arm, 0] = -kd * x0 * (1.0 + r2) + state[arm, 2]
        force[arm, 1] = -kd * x1 * (1.0 + r2) + state[arm, 3]
        force[arm, 2] = -k[5] * z / k[6]
        qfrc_applied[port_d[arm]] = force[arm, 0]
        qfrc_applied[port_d[arm] + 1] = force[arm, 1]
        qfrc_applied[ins_d[arm]] = force[arm, 2]


@numba.njit(cache=True)
def _tool_frame_into(pose: Array, site_xpos: Array, site_xmat: Array, tip_site: int,
                     base_pos: Array, base_rot_t: Array) -> None:
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += base_rot_t[i, k] * site_xmat[tip_site, 3 * k + j]
            pose[i, j] = acc
        acc = 0.0
        for k in range(3):
            acc += base_rot_t[i, k] * (site_xpos[tip_site, k] - base_pos[k])
        pose[i, 3] = acc
    pose[3, 0] = pose[3, 1] = pose[3, 2] = 0.0
    pose[3, 3] = 1.0


@numba.njit(cache=True)
def tool_frame(site_xpos: Array, site_xmat: Array, tip_site: int, base_pos: Array,
               base_rot_t: Array) -> Array:
    """(4, 4) tool-tip frame {B} in the robot's base frame {S}."""
    pose = np.zeros((4, 4))
    _tool_frame_into(pose, site_xpos, site_xmat, tip_site, base_pos, base_rot_t)
    return pose


@numba.njit(cache=True)
def _fbg_into(out: Array, qfrc_passive: Array, port_dof: int, site_xmat: Array, tip_site: int,
              tip_force_world: Array, bias: Array, noise: Array, noise_sd: float,
              resolution: float) -> None:
    out[0], out[1] = qfrc_passive[port_dof], qfrc_passive[port_dof + 1]
    for j in range(3):  # rot^T f
        out[2 + j] = (site_xmat[tip_site, j] * tip_force_world[0]
                      + site_xmat[tip_site, 3 + j] * tip_force_world[1]
                      + site_xmat[tip_site, 6 + j] * tip_force_world[2])
    for i in range(5):
        out[i] = np.round((out[i] + (bias[i] + noise_sd * noise[i])) / resolution) * resolution


@numba.njit(cache=True)
def fbg(qfrc_passive: Array, port_dof: int, site_xmat: Array, tip_site: int,
        tip_force_world: Array, bias: Array, noise: Array, noise_sd: float,
        resolution: float) -> Array:
    """(5,) FBG reading: sclera F_x, F_y then tip force, in {B}, with bias, averaged noise and
    resolution (round half to even, as numpy.round)."""
    out = np.empty(5)
    _fbg_into(out, qfrc_passive, port_dof, site_xmat, tip_site, tip_force_world, bias, noise,
              noise_sd, resolution)
    return out


# Layout of one arm's row of sensors()'s output (READING_COLUMNS wide).
R_Q, R_QD, R_POSE, R_SCLERA, R_TIP, R_DEPTH = 0, 5, 10, 26, 28, 31
READING_COLUMNS = 32


@numba.njit(cache=True)
def sensors(site_xpos: Array, site_xmat: Array, qpos: Array, qvel: Array,
            qfrc_passive: Array, idx: IntArray, arm_k: Array, port_force: Array,
            sclera: Array, surgical: bool, tip_force: Array, noise: Array, k: Array,
            fresh: bool, out: Array) -> None:
    """Both tools' readings after a tick, one row of ``out`` (n_arms, READING_COLUMNS) per arm:
    joint positions and velocities, the tip frame in {S} (:func:`tool_frame`, row-major), and
    where ``fresh`` (a new FBG update) the FBG reading (:func:`fbg`) and the depth estimate.

    ``idx`` (n_arms, 13) = qpos addresses (5), qvel addresses (5), tip site, insertion qpos
    address, port dof; ``arm_k`` (n_arms, 17) = base position (3), base rotation transposed
    (9, row-major), FBG bias (5); ``k`` = (noise sd, resolution, depth noise sd); ``noise``
    (11,) standard normals (5 per tool, then the depth's, shared). ``surgical``: the sclera
    force is the total lateral force, ``sclera`` (2 n_arms,) = damping (qfrc_passive) +
    ``port_force``, written here first; otherwise the lateral slides' passive force."""
    for arm in range(idx.shape[0]):
        row = out[arm]
        for j in range(5):
            row[R_Q + j] = qpos[idx[arm, j]]
            row[R_QD + j] = qvel[idx[arm, 5 + j]]
        tip = idx[arm, 10]
        _tool_frame_into(row[R_POSE:R_SCLERA].reshape((4, 4)), site_xpos, site_xmat, tip,
                         arm_k[arm, 0:3], arm_k[arm, 3:12].reshape((3, 3)))
        port = idx[arm, 12]
        if surgical:
            sclera[2 * arm] = qfrc_passive[port] + port_force[arm, 0]
            sclera[2 * arm + 1] = qfrc_passive[port + 1] + port_force[arm, 1]
        if fresh:
            src, off = (sclera, 2 * arm) if surgical else (qfrc_passive, port)
            _fbg_into(row[R_SCLERA:R_DEPTH], src, off, site_xmat, tip, tip_force[arm],
                      arm_k[arm, 12:17], noise[5 * arm : 5 * arm + 5], k[0], k[1])
            row[R_DEPTH] = qpos[idx[arm, 11]] + k[2] * noise[10]


@numba.njit(cache=True)
def polyline_distance(p: Array, a: Array, ab: Array, ab2: Array) -> float:
    """Distance from point p (3,) to the polyline of segments a[k] + t ab[k], t in [0, 1]."""
    best = math.inf
    for k in range(a.shape[0]):
        t = ((p[0] - a[k, 0]) * ab[k, 0] + (p[1] - a[k, 1]) * ab[k, 1]
             + (p[2] - a[k, 2]) * ab[k, 2]) / ab2[k]
        t = min(max(t, 0.0), 1.0)
        dx = a[k, 0] + t * ab[k, 0] - p[0]
        dy = a[k, 1] + t * ab[k, 1] - p[1]
        dz = a[k, 2] + t * ab[k, 2] - p[2]
        best = min(best, dx * dx + dy * dy + dz * dz)
    return math.sqrt(best)
