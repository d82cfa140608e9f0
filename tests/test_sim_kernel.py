"""The simulator's compiled arithmetic (sherlearn.robot.sim.kernel) against plain numpy formulas."""

import numpy as np
import pytest

from sherlearn.robot.sim import kernel

RNG = np.random.default_rng(7)
K, REACH, R_RET, R_PIN = 300.0, 0.0002, 0.0056, 0.0003


def _cross(a, b):
    return np.cross(a, b)


def reference_contacts(site_xpos, xipos, tips, tools, pins, eye):
    xfrc = np.zeros((xipos.shape[0], 6))
    forces, pin_pen, retina_pen, eye_torque = np.zeros((2, 3)), np.zeros(len(pins)), 0.0, np.zeros(3)
    for arm in range(2):
        tip = site_xpos[tips[arm]]
        force = np.zeros(3)
        dist = np.linalg.norm(tip)
        pen = dist + REACH - R_RET
        if pen > 0:
            force -= K * pen * tip / dist
            if arm == 0:
                retina_pen = pen
        if arm == 0:
            off = tip - site_xpos[pins]
            dn = np.linalg.norm(off, axis=1)
            ppen = R_PIN + REACH - dn
            hit = ppen > 0
            force += (K * ppen[hit] / np.maximum(dn[hit], 1e-9)) @ off[hit]
            pin_pen = np.maximum(ppen, 0.0)
        forces[arm] = force
        if force.any():
            xfrc[tools[arm], :3] = force
            xfrc[tools[arm], 3:] = _cross(tip - xipos[tools[arm]], force)
            eye_torque -= _cross(tip, force)
    xfrc[eye, 3:] = eye_torque
    return xfrc, forces, pin_pen, retina_pen


@pytest.mark.parametrize("trial", range(200))
def test_contacts_match_the_formulas(trial) -> None:
    nsite, nbody = 8, 5
    pins, tips, tools, eye = np.array([4, 5, 6, 7]), np.array([0, 1]), np.array([2, 3]), 1
    site_xpos = RNG.normal(0, 0.003, (nsite, 3))
    pin_dir = RNG.normal(size=(4, 3))
    site_xpos[pins] = 0.0054 * pin_dir / np.linalg.norm(pin_dir, axis=1, keepdims=True)
    if trial % 2:  # right tip right at a pin, so pin contacts happen
        site_xpos[0] = site_xpos[pins[trial % 4]] + RNG.normal(0, 0.0002, 3)
    if trial % 3 == 0:  # tips beyond the retina
        site_xpos[tips] *= 0.0056 / np.linalg.norm(site_xpos[tips], axis=1, keepdims=True) * 1.01
    xipos = RNG.normal(0, 0.01, (nbody, 3))
    xfrc = RNG.normal(size=(nbody, 6))  # stale values must be cleared
    forces, pin_pen = np.full((2, 3), np.nan), np.full(4, np.nan)
    ret = kernel.contacts(site_xpos, xipos, xfrc, tips, tools, pins, eye, K, REACH, R_RET, R_PIN,
                          forces, pin_pen)
    x_ref, f_ref, p_ref, r_ref = reference_contacts(site_xpos, xipos, tips, tools, pins, eye)
    assert np.allclose(xfrc, x_ref, rtol=1e-12, atol=1e-15)
    assert np.allclose(forces, f_ref, rtol=1e-12, atol=1e-15)
    assert np.allclose(pin_pen, p_ref, rtol=1e-12, atol=1e-18)
    assert ret == pytest.approx(r_ref, rel=1e-12, abs=1e-18)


def test_tool_frame_fbg_and_polyline_match_the_formulas() -> None:
    for _ in range(200):
        q, _ = np.linalg.qr(RNG.normal(size=(3, 3)))
        site_xmat = RNG.normal(size=(3, 9))
        site_xmat[1] = q.reshape(-1)
        site_xpos = RNG.normal(size=(3, 3))
        base_rot_t, base_pos = np.linalg.qr(RNG.normal(size=(3, 3)))[0], RNG.normal(size=3)
        pose = kernel.tool_frame(site_xpos, site_xmat, 1, base_pos, base_rot_t)
        assert np.allclose(pose[:3, :3], base_rot_t @ q, atol=1e-14)
        assert np.allclose(pose[:3, 3], base_rot_t @ (site_xpos[1] - base_pos), atol=1e-14)
        assert np.array_equal(pose[3], [0, 0, 0, 1])
        qfrc, f_world = RNG.normal(0, 0.05, 9), RNG.normal(0, 0.01, 3)
        bias, z, sd, res = RNG.normal(0, 5e-4, 5), RNG.normal(size=5), 3e-4, 2.5e-4
        meas = np.r_[qfrc[3:5], q.T @ f_world]
        expect = np.round((meas + (bias + sd * z)) / res) * res
        got = kernel.fbg(qfrc, 3, site_xmat, 1, f_world, bias, z, sd, res)
        assert np.allclose(got, expect, atol=1e-15)
        assert np.allclose(got / res, np.round(got / res), atol=1e-9)  # on the resolution grid
        pts = RNG.normal(size=(7, 3))
        a, ab = pts[:-1], pts[1:] - pts[:-1]
        p = RNG.normal(size=3)
        t = np.clip(((p - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
        ref = np.sqrt(((a + t[:, None] * ab - p) ** 2).sum(1).min())
        assert kernel.polyline_distance(p, a, ab, (ab * ab).sum(1)) == pytest.approx(ref, rel=1e-12)
