"""The closed loop's fast paths give the very numbers of the definitions they replace (bit for
bit): kernel.sensors against tool_frame and fbg, SimPair.truth against its parts,
SimTaskV1.report against SimTask.report and view_angle, polar_angle against its formula."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sherlearn.env.factory import make_env
from sherlearn.env.layout import DOWN, polar_angle, view_angle
from sherlearn.env.task import SimTask
from sherlearn.params import ARMS
from sherlearn.robot.sim import kernel

RNG = np.random.default_rng(11)


def _polar_reference(p: np.ndarray) -> float:
    u = p / max(math.sqrt(float(p @ p)), 1e-12)
    return math.acos(max(-1.0, min(1.0, float(u @ DOWN))))


def test_polar_angle_is_its_formula_bit_for_bit() -> None:
    pts = [RNG.normal(size=3) * RNG.uniform(1e-14, 1e-2) for _ in range(5000)]
    pts += [np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]),
            np.array([1e-300, 0.0, 0.0]), np.array([np.inf, 0.0, 0.0]),
            np.array([np.nan, 0.0, 1.0]), np.array([0.0, -0.0, -0.0])]
    for p in pts:
        with np.errstate(invalid="ignore"):  # the infinite point: NaN both ways
            got, ref = polar_angle(p), _polar_reference(p)
        assert got == ref or (math.isnan(got) and math.isnan(ref)), p


@pytest.mark.parametrize("surgical", [False, True])
def test_sensors_kernel_is_tool_frame_and_fbg(surgical: bool) -> None:
    nsite, nq = 6, 24
    site_xpos, site_xmat = RNG.normal(size=(nsite, 3)), RNG.normal(size=(nsite, 9))
    qpos, qvel, qfrc = RNG.normal(size=nq), RNG.normal(size=nq), RNG.normal(0, 0.05, nq)
    idx = np.array([[*range(0, 5), *range(5, 10), 1, 10, 12],
                    [*range(11, 16), *range(16, 21), 4, 21, 22]], dtype=np.intp)
    arm_k = RNG.normal(size=(2, 17))
    port_force, tip_force = RNG.normal(0, 0.01, (2, 3)), RNG.normal(0, 0.01, (2, 3))
    noise, k = RNG.normal(size=11), np.array([3e-4, 2.5e-4, 1e-4])
    sclera = np.zeros(4)
    out = np.full((2, kernel.READING_COLUMNS), np.nan)
    kernel.sensors(site_xpos, site_xmat, qpos, qvel, qfrc, idx, arm_k, port_force, sclera,
                   surgical, tip_force, noise, k, True, out)
    for arm in range(2):
        row, port = out[arm], idx[arm, 12]
        assert np.array_equal(row[kernel.R_Q : kernel.R_QD], qpos[idx[arm, :5]])
        assert np.array_equal(row[kernel.R_QD : kernel.R_POSE], qvel[idx[arm, 5:10]])
        pose = kernel.tool_frame(site_xpos, site_xmat, idx[arm, 10], arm_k[arm, :3],
                                 arm_k[arm, 3:12].reshape(3, 3).copy())
        assert np.array_equal(row[kernel.R_POSE : kernel.R_SCLERA].reshape(4, 4), pose)
        if surgical:
            lateral = qfrc[port : port + 2] + port_force[arm, :2]
            assert np.array_equal(sclera[2 * arm : 2 * arm + 2], lateral)
            src, off = sclera, 2 * arm
        else:
            src, off = qfrc, port
        meas = kernel.fbg(src, off, site_xmat, idx[arm, 10], tip_force[arm], arm_k[arm, 12:],
                          noise[5 * arm : 5 * arm + 5], k[0], k[1])
        assert np.array_equal(row[kernel.R_SCLERA : kernel.R_DEPTH], meas)
        assert row[kernel.R_DEPTH] == float(qpos[idx[arm, 11]]) + k[2] * float(noise[10])
    stale = out.copy()
    kernel.sensors(site_xpos, site_xmat, qpos, qvel, qfrc, idx, arm_k, port_force, sclera,
                   surgical, tip_force, noise, k, False, out)  # no FBG update: kept as it was
    assert np.array_equal(out[:, kernel.R_SCLERA :], stale[:, kernel.R_SCLERA :])


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_truth_and_v1_report_are_their_definitions(version: str) -> None:
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env(version=version, vision=False)
    try:
        obs, _ = env.reset(seed=4)
        policy, sim = ScriptedSurgeon(), env.sim
        for t in range(400):
            obs, *_ = env.step(policy(obs))
            if t % 20:
                continue
            truth = sim.truth()
            qe = sim.data.qpos[sim.eye_qadr : sim.eye_qadr + 3]
            assert truth.eye_rotation_rad == float(np.linalg.norm(qe))
            for arm in ARMS:
                assert np.array_equal(truth.sclera_force[arm], sim.true_sclera_force(arm))
                tip = sim.data.site_xpos[sim.arms[arm].tip_site]
                assert np.array_equal(truth.tip_world[arm], tip)
                reading = sim.reading(arm)
                assert np.array_equal(reading.q, sim.data.qpos[sim.arms[arm].qadr])
                assert np.array_equal(reading.qd, sim.data.qvel[sim.arms[arm].dadr])
                assert reading.tip_pose.shape == (4, 4)
            if version == "v0":
                continue
            rep, ref = env.task.report(), SimTask.report(env.task)
            assert list(rep)[: len(ref)] == list(ref)
            for key, value in ref.items():
                assert np.array_equal(rep[key], value), key
            trial = env.task.trial
            angle = view_angle(trial.eye_rotation(), trial.current().eye_pos)
            assert rep["target_view_angle_rad"] == angle
            assert rep["target_in_view"] == trial.in_view(trial.eye_rotation(),
                                                          trial.current().eye_pos)
    finally:
        env.close()
