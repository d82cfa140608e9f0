"""sherlearn/VesselFollowing-v1: generated layouts, the microscope's view rule, who can do it."""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import sherlearn  # noqa: F401 - registers the ids
from sherlearn.env import ENV_ID_V1
from sherlearn.env.factory import EnvConfig, make_env
from sherlearn.env.layout import (
    VESSELS,
    LayoutConfig,
    generate_layout,
    hover_radius,
    layout_wrist_needed,
    pin_depths,
    polar_angle,
    rotation_needed,
    rotation_to_view,
    view_angle,
)
from sherlearn.env.task import vessel_order_text
from sherlearn.env.task_v1 import VIEW_MARGIN_RAD
from sherlearn.params import EyeParams
from sherlearn.robot.sim.pair import Truth, scene_path

EYE = EyeParams()
CFG = LayoutConfig()


@pytest.fixture(scope="module")
def env():
    e = make_env(version="v1", safety="off")
    yield e
    e.close()


def _rot(rv: np.ndarray) -> np.ndarray:
    quat, rot = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(quat, rv / np.linalg.norm(rv), float(np.linalg.norm(rv)))
    mujoco.mju_quat2Mat(rot, quat)
    return rot.reshape(3, 3)


def test_layouts_need_10_to_15_deg_and_several_mm_of_depth() -> None:
    far, spans = [], []
    for seed in range(20):
        lay = generate_layout(np.random.default_rng(seed), EYE)
        need = lay.pin_rotation_needed()
        far.append(max(need.values()))
        assert min(need.values()) == 0.0  # one pin in view at rest
        depths = pin_depths(lay, EYE, hover_radius(EYE))
        spans.append(max(depths.values()) - min(depths.values()))
        # the right SHER reaches every waypoint through its port, inside its +-30 deg wrist
        assert layout_wrist_needed(lay, EYE, CFG.view_margin_rad) <= CFG.max_wrist_rad
    far_deg = np.degrees(far)
    assert far_deg.min() >= 10.0 and far_deg.max() <= 12.5 + 1e-9
    assert far_deg.max() + math.degrees(VIEW_MARGIN_RAD) < math.degrees(EYE.safe_rotation_rad)
    assert min(spans) >= CFG.min_depth_range_m


def test_layout_geometry() -> None:
    lay = generate_layout(np.random.default_rng(7), EYE)
    r = EYE.retina_radius_m
    assert np.allclose(np.linalg.norm(lay.intersection), r)
    assert polar_angle(lay.intersection) <= CFG.intersection_polar_max_rad + 1e-9
    for v in VESSELS:
        trunk, branch = lay.trunks[v], lay.branches[v]
        assert trunk.shape == (CFG.points_per_vessel, 3)
        assert np.allclose(np.linalg.norm(trunk, axis=1), r)
        assert np.allclose(np.linalg.norm(branch, axis=1), r)
        assert np.allclose(trunk[0], lay.intersection)
        assert np.min(np.linalg.norm(trunk - branch[0], axis=1)) < 1e-12  # branches off it
        # curved: the middle point lies off the great circle through its ends
        n = np.cross(trunk[0], trunk[-1])
        assert abs(trunk[len(trunk) // 2] @ n / np.linalg.norm(n)) > 1e-4
    same = generate_layout(np.random.default_rng(7), EYE)
    assert all(np.array_equal(same.trunks[v], lay.trunks[v]) for v in VESSELS)


def test_wrist_geometry_matches_the_kinematics() -> None:
    """wrist_angle_needed inverts the SHER's shaft direction (sherlearn.kinematics)."""
    from sherlearn.env.layout import right_port_eye, wrist_angle_needed
    from sherlearn.kinematics import SherKinematics
    from sherlearn.params import ROBOTS

    kin = SherKinematics.from_params(ROBOTS["right"])
    for yaw, pitch in ((0.2, 0.1), (-0.3, 0.0), (0.1, -0.25)):
        shaft = kin.forward(np.array([0.0, 0.0, 0.0, yaw, pitch]))[:3, 2]
        p = right_port_eye(EYE) + 0.02 * shaft
        assert wrist_angle_needed(p, np.zeros(3), EYE) == pytest.approx(max(abs(yaw), abs(pitch)))


def test_view_geometry() -> None:
    p = 0.011 * np.array([math.sin(math.radians(45)), 0.0, -math.cos(math.radians(45))])
    half = math.radians(35)
    assert rotation_needed(p, half) == pytest.approx(math.radians(10))
    rv = rotation_to_view(p, half, math.radians(1))
    assert view_angle(_rot(rv), p) == pytest.approx(math.radians(34))


def test_scene_shows_the_layout(env) -> None:
    _, info = env.reset(seed=3)
    sim, lay = env.sim, env.task.layout
    for k, v in enumerate(VESSELS):  # eye at rest: eye frame = world
        assert np.allclose(sim.data.site_xpos[sim.pin_sites[k]], lay.pin(v))
        assert np.allclose(sim.vessel_world(v)[[0, -1]], lay.trunks[v][[0, -1]])
    assert np.allclose(sim.intersection_world(), lay.intersection)
    assert info["task"] == vessel_order_text(info["vessel_order"])
    env.reset(seed=4)
    assert not np.allclose(env.task.layout.pin("red"), lay.pin("red"))


def test_v0_scene_and_task_unchanged() -> None:
    e = make_env()
    try:
        assert type(e.task).__name__ == "SimTask" and e.time_limit_s == 60.0
        fresh = mujoco.MjModel.from_xml_path(str(scene_path()))
        e.reset(seed=3)
        assert np.array_equal(e.sim.model.geom_pos, fresh.geom_pos)
        assert np.array_equal(e.sim.model.site_pos, fresh.site_pos)
    finally:
        e.close()


def _truth(env, tip: np.ndarray, pin_pen: np.ndarray | None = None) -> Truth:
    t = env.sim.truth()
    return Truth(t.sclera_force, {"right": tip, "left": t.tip_world["left"]}, 0.0,
                 np.zeros(4) if pin_pen is None else pin_pen, t.eye_rotation_rad)


def test_waypoints_and_pins_count_in_view_only(env, monkeypatch) -> None:
    env.reset(seed=0)
    trial = env.task.trial
    far = max(VESSELS, key=lambda v: env.task.layout.pin_rotation_needed()[v])
    k = next(i for i, w in enumerate(trial.state.waypoints) if w.vessel == far and not w.is_pin
             and rotation_needed(w.eye_pos, CFG.view_half_angle_rad) > 0)
    trial.state.index = k
    wp = trial.current()
    ev = trial.update(_truth(env, wp.eye_pos.copy()), 0.02)  # eye at rest: out of view
    assert ev["out_of_view"] == 1.0 and trial.state.index == k
    assert trial.state.view_blocked_ticks == 1
    pen = np.zeros(4)
    pen[VESSELS.index(far)] = 1e-5
    ev = trial.update(_truth(env, wp.eye_pos.copy(), pen), 0.02)
    assert ev["pin_out_of_view"] == 1.0 and far not in trial.state.pins_touched
    rv = rotation_to_view(env.task.layout.pin(far), CFG.view_half_angle_rad, math.radians(1))
    rot = _rot(rv)  # the eye turned as the task says: the pin's vessel is in view
    monkeypatch.setattr(trial, "eye_rotation", lambda: rot)
    assert trial.in_view(rot, wp.eye_pos)
    ev = trial.update(_truth(env, rot @ wp.eye_pos), 0.02)
    assert ev["waypoint"] == 1.0 and trial.state.index == k + 1
    while not trial.current().is_pin:
        trial.state.index += 1
    ev = trial.update(_truth(env, rot @ trial.current().eye_pos, pen), 0.02)
    assert ev["pin"] == 1.0 and far in trial.state.pins_touched


def test_gym_make_v1_and_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    e = gym.make(ENV_ID_V1, time_limit_s=1.0)
    try:
        u = e.unwrapped
        assert type(u.task).__name__ == "SimTaskV1" and u.time_limit_s == 1.0
        check_env(u, skip_render_check=True)
        _, info = u.reset(seed=1)
        assert "view_rotation_needed_rad" in u.task.report()
        assert "view_rotation_needed_rad" not in {k.split(".")[-1] for k in u.observation_space}
    finally:
        e.close()
    assert EnvConfig(version="v1").episode_s == 120.0


def test_scripted_surgeon_fails_v1_for_the_view(env) -> None:
    from sherlearn.teleop.scripted import ScriptedSurgeon

    obs, _ = env.reset(seed=0)
    policy = ScriptedSurgeon()
    for _ in range(3000):  # 30 s: it reaches an out-of-view waypoint and stays stuck there
        obs, _, term, trunc, info = env.step(policy(obs))
        if env.task.trial.state.view_blocked_ticks > 200:
            break
    rep = env.task.report()
    assert rep["view_blocked_ticks"] > 200 and not info["success"]
    assert not rep["target_in_view"] and rep["progress"] < 1.0


def test_an_eye_turning_strategy_succeeds() -> None:
    """A privileged strategy that turns the eye as the task's view_rotation_needed says, in
    barrier mode (no tick over the limit)."""
    from benchmarks.task_v1 import EyeTurner

    env = make_env(version="v1", safety="barrier")
    obs, info = env.reset(seed=0)
    assert "view_rotation_needed_rad" in info and "target_in_view" in info
    policy = EyeTurner(env)
    for _ in range(12000):
        obs, _, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            break
    rep = env.task.report()
    env.close()
    assert info["success"], rep
    assert math.degrees(rep["max_eye_rotation_rad"]) > 10.0
    assert rep["max_eye_rotation_rad"] < EYE.safe_rotation_rad


def test_import_sherlearn_registers_v1_by_name() -> None:
    import subprocess
    import sys

    code = ("import sys, sherlearn, gymnasium as gym\n"
            f"spec = gym.spec({ENV_ID_V1!r})\n"
            "assert spec.entry_point == 'sherlearn.env.factory:gym_entry', spec\n"
            "assert spec.kwargs == {'version': 'v1'}, spec.kwargs\n"
            "assert 'sherlearn.env.factory' not in sys.modules\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_seeds_image_does_not_depend_on_the_episodes_before_it() -> None:
    """The fundus disc is sized per layout from the scene's own size (it once only grew, so
    seed 11 after seed 3 rendered differently from a fresh seed 11)."""
    from sherlearn.env.factory import make_env

    def frame(seeds: list[int]) -> np.ndarray:
        env = make_env(version="v1", vision=False, render_mode="rgb_array", width=96, height=96)
        for s in seeds:
            env.reset(seed=s)
        img = np.asarray(env.render())
        env.close()
        return img

    assert np.array_equal(frame([3, 11]), frame([11]))
