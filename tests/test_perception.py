"""The microscope perception (sherlearn.perception) and the environment's vision step, pinned
against independent sources: MuJoCo's segmentation render and its site positions (the camera
model and the detector), the simulator's waypoints on a full v1 expert episode (the tracker).

Figures measured when the bars were set (benchmarks/perception.py, seeds 1-3): pin centres
0.13 px median, 0.35 px max; vessel pixels precision 1.000, recall 0.85; the tracker's target
direction within 60 deg of the privileged waypoint's on 78-90 % of frames.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from sherlearn.env.factory import make_env
from sherlearn.env.vision import VisionConfig, VisionStep
from sherlearn.errors import ConfigError
from sherlearn.features import OBSERVATION_FEATURES, VISION_FEATURE, state_index
from sherlearn.perception import COLOURS, PinholeCamera, TaskTracker
from sherlearn.robot.sim.pair import VESSELS

SITE = int(mujoco.mjtObj.mjOBJ_SITE)
GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)
TIP, TARGET = state_index("right_tip_px"), state_index("target_dx")


def segment(env, height, width):
    seg = mujoco.Renderer(env.backend.model, height, width)
    seg.enable_segmentation_rendering()
    seg.update_scene(env.backend.data, camera="microscope")
    ids = seg.render().copy()
    seg.close()
    return ids


def site_uv(env, camera, site):
    sim = env.backend
    return camera.project(sim.world_to_base("right", sim.data.site_xpos[site]))


def visible_pins(env, camera, ids):
    """(vessel, true image position) of each pin wholly in the field and unoccluded."""
    sim, out = env.backend, []
    h, w = ids.shape[:2]
    px_per_m = camera.fx / camera.depth_of(sim.world_to_base("right", np.array([0, 0, -0.011])))
    for k, v in enumerate(VESSELS):
        site = int(sim.pin_sites[k])
        uv, r = site_uv(env, camera, site), sim.model.site_size[site, 0] * px_per_m
        seen = ((ids[..., 0] == site) & (ids[..., 1] == SITE)).sum()
        if math.hypot(uv[0] - w / 2, uv[1] - h / 2) < min(h, w) / 2 - r - 1 and (
                seen >= 0.9 * math.pi * r * r):
            out.append((v, uv))
    return out


@pytest.fixture(scope="module")
def episode():
    """One full v1 expert episode (seed 3) with the vision step: per camera frame the vision
    vector and the privileged target's image direction; every 25th frame the image, the
    segmentation and the true pin / intersection positions."""
    from sherlearn.teleop.expert import ScriptedExpert

    env = make_env(version="v1")
    vs = env.vision
    obs, info = env.reset(seed=3)
    pol = ScriptedExpert(control_dt_s=env.control_dt_s)
    pol.reset()
    rows, samples, pins_at = [], [], []
    for t in range(1, 12001):
        obs, _, term, trunc, info = env.step(pol(obs))
        if len(info["pins_touched"]) > len(pins_at):
            pins_at.append(t // vs.every)
        if t % vs.every == 0:
            state = obs["observation.state"].astype(float)
            tip = state[TIP:TIP + 3]
            a, b = vs.camera.project(np.stack([tip, tip + state[TARGET:TARGET + 3]]))
            rows.append(np.concatenate([obs["observation.vision"], (b - a) / vs.camera.width]))
            if len(rows) % 25 == 1:
                ids = segment(env, vs.config.height, vs.config.width)
                inter = site_uv(env, vs.camera, env.backend.intersection_site)
                samples.append((vs.frame.copy(), ids, visible_pins(env, vs.camera, ids), inter))
        if term or trunc:
            break
    env.close()
    return SimpleNamespace(rows=np.array(rows), samples=samples, info=info, vision=vs,
                           order=info["vessel_order"], pins_at=pins_at)


def test_projection_lands_on_the_rendered_site():
    """Pin spheres and the intersection: the centroid of their pixels in MuJoCo's segmentation
    render is where the camera model projects their centres (two sizes, one not square)."""
    env = make_env(version="v1", vision=False)
    env.reset(seed=5)
    model, data = env.backend.model, env.backend.data
    for h, w in ((128, 128), (120, 160)):
        cam = PinholeCamera.from_mujoco(model, data, w, h)
        ids = segment(env, h, w)
        sites = [int(s) for s in env.backend.pin_sites] + [env.backend.intersection_site]
        n = 0
        for site in sites:
            mine = (ids[..., 0] == site) & (ids[..., 1] == SITE)
            uv = site_uv(env, cam, site)
            pos = env.backend.world_to_base("right", data.site_xpos[site])
            r = model.site_size[site, 0] * cam.fx / cam.depth_of(pos)
            inside = r + 1 < uv[0] < w - r - 1 and r + 1 < uv[1] < h - r - 1
            if not inside or mine.sum() < 0.9 * math.pi * r * r or mine.sum() < 8:
                continue  # cut by the image's edge or occluded by a tool
            vs, us = np.nonzero(mine)
            centroid = np.array([us.mean() + 0.5, vs.mean() + 0.5])
            assert np.hypot(*(centroid - uv)) < 0.5, (h, w, site)
            n += 1
        assert n >= 2
    env.close()


def test_camera_json_round_trip(tmp_path):
    env = make_env(version="v1", vision=False)
    cam = env_camera = PinholeCamera.from_mujoco(env.backend.model, env.backend.data, 128, 128)
    path = tmp_path / "cam.json"
    cam.to_json(path)
    back = PinholeCamera.from_json(path)
    pts = np.array([[-0.0288, 0.001, -0.006], [-0.025, -0.002, -0.004]])
    np.testing.assert_allclose(back.project(pts), env_camera.project(pts), atol=1e-9)
    path.write_text('{"width": 128}')
    with pytest.raises(ConfigError, match="lacks"):
        PinholeCamera.from_json(path)
    env.close()


def test_detector_against_segmentation(episode):
    """Pin centres within 0.75 px of the truth; vessel pixels: precision >= 0.98, recall >= 0.75
    (a vessel's anti-aliased 1-2 px edge pixels blend with the fundus); the intersection within
    0.5 mm (median)."""
    det = episode.vision.tracker.detector
    errors, inter_err, tp, found, true = [], [], 0, 0, 0
    for frame, ids, pins, inter in episode.samples:
        labels = det.labels(frame)
        for v, uv in pins:
            blob = det.pin(labels, v)
            assert blob is not None, f"missed the unoccluded {v} pin"
            errors.append(np.hypot(*(blob.uv - uv)))
        got = det.intersection(labels)
        if got is not None:
            inter_err.append(np.hypot(*(got.uv - inter)))
        model = episode.vision.backend.model
        for k, v in enumerate(COLOURS):
            rgba = model.site_rgba[model.site(f"pin_{v}").id]
            geoms = [g for g in range(model.ngeom) if np.allclose(model.geom_rgba[g], rgba)]
            want = (np.isin(ids[..., 0], geoms) & (ids[..., 1] == GEOM)) | (
                (ids[..., 0] == model.site(f"pin_{v}").id) & (ids[..., 1] == SITE))
            mine = labels == k + 1
            tp, found, true = tp + (want & mine).sum(), found + mine.sum(), true + want.sum()
    assert len(errors) >= 10 and max(errors) < 0.75
    assert tp / found >= 0.98 and tp / true >= 0.75
    assert np.median(inter_err) < 0.5 * episode.vision.tracker.px_per_mm


def test_tracker_follows_the_trial(episode):
    """On a successful expert trial: every vessel done by the end; each pin's phase change
    (to_pin 1 -> 0) never before the simulator counts its touch (a pin counts only in view)
    and at most 8 frames (0.32 s) after it; the target direction within 60 deg of the privileged waypoint's on >= 75 % of
    the frames where that waypoint is > 3 px away."""
    rows = episode.rows
    assert episode.info["success"]
    assert rows[-1, 9] == pytest.approx(1.0)
    flips = list(np.nonzero(np.diff(rows[:, 8]) < 0)[0] + 1)
    assert len(flips) == len(episode.pins_at) == 4
    for flip, touch in zip(flips, episode.pins_at, strict=True):
        assert touch <= flip <= touch + 8, (flips, episode.pins_at)
    want, got = rows[:, 10:12], rows[:, :2]
    far = np.hypot(*want.T) * episode.vision.camera.width > 3.0
    cos = (want * got).sum(axis=1) / (np.hypot(*want.T) * np.hypot(*got.T) + 1e-12)
    assert (cos[far] > 0.5).mean() >= 0.75
    assert rows[:, 2].mean() > 0.8  # target seen on most frames


def test_v0_observation_unchanged_without_vision():
    env = make_env()
    cam = env.backend.model.camera("microscope").id
    assert env.vision is None and env.backend.model.cam_fovy[cam] == 14.0
    assert env.backend.model.vis.quality.offsamples == 4
    obs, _ = env.reset(seed=0)
    assert set(obs) == {f.key for f in OBSERVATION_FEATURES} == set(env.observation_space.spaces)
    env.close()
    env = make_env(vision=True)  # asked for: v0 runs the step too
    obs, _ = env.reset(seed=0)
    assert obs[VISION_FEATURE.key].shape == (VISION_FEATURE.dim,)
    assert VISION_FEATURE.key in env.observation_space.spaces
    env.close()


def test_vision_step_rate_and_hold():
    env = make_env(version="v1")
    assert env.vision.every == 4 and env.vision.rate_hz == 25
    obs, _ = env.reset(seed=1)
    times = []
    for _ in range(8):
        obs, *_ = env.step(np.zeros(12, dtype=np.float32))
        times.append(env.vision.frame_time_s)
        assert obs[VISION_FEATURE.key].dtype == np.float32
    t0 = env.vision.frame_time_s - 0.08
    assert np.array(times) - t0 == pytest.approx([0, 0, 0, 0.04, 0.04, 0.04, 0.04, 0.08])
    assert env.microscope_frame is env.vision.frame and env.microscope_frame.shape == (128, 128, 3)
    env.close()
    with pytest.raises(ConfigError, match="divide"):
        VisionConfig(rate_hz=30).every(0.01)


def test_vision_needs_a_camera_and_an_order():
    backend = SimpleNamespace(control_dt_s=0.01)
    cam = PinholeCamera.from_fovy(0.15, 64, 64, np.eye(3), np.array([0.0, 0.0, 0.1]))
    step = VisionStep(backend, cam, np.zeros(3))  # type: ignore[arg-type]
    obs = SimpleNamespace(time_s=0.0, arms={"right": SimpleNamespace(tip_pose=np.eye(4))})
    with pytest.raises(ConfigError, match="camera"):
        step.reset(("red", "green", "blue", "yellow"), obs)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="vessel order"):
        TaskTracker(9.0).reset(("purple",))


def test_with_a_tip_force_sensor_only_a_contact_at_the_pin_counts_as_the_touch():
    """A learned policy that wavers near a pin or turns back before it fooled the image-only
    rules (closest approach, turn-back) into the next vessel; with the FBG tip force the touch
    needs a contact (>= contact_n) at the pin, or out along the vessel for a pin never seen."""
    tr = TaskTracker(9.0)
    tr.reset(("red", "green", "blue", "yellow"))
    st = tr.state
    st.started, st.intersection, st.pin = True, np.array([10.0, 10.0]), np.array([60.0, 10.0])
    for u in (50.0, 57.0, 59.5, 55.0, 40.0, 20.0):  # up to the pin and back, no contact
        tr._advance(np.array([u, 10.0]), 0.8e-3)
    assert st.to_pin and st.vessel == 0
    tr._advance(np.array([59.0, 10.0]), 5e-3)  # a press at the pin
    assert not st.to_pin
    tr.reset(("red", "green", "blue", "yellow"))  # the image-only rules, without the sensor
    st = tr.state
    st.started, st.intersection, st.pin = True, np.array([10.0, 10.0]), np.array([60.0, 10.0])
    for u in (50.0, 57.0, 40.0, 20.0):
        tr._advance(np.array([u, 10.0]))
    assert not st.to_pin  # turned back 1 mm after 2 mm out: counted as touched
    tr.reset(("red", "green", "blue", "yellow"))  # a pin never seen (under the shaft)
    st = tr.state
    st.started, st.intersection = True, np.array([10.0, 10.0])
    tr._advance(np.array([14.0, 10.0]), 5e-3)  # a contact near the intersection: not the pin
    assert st.to_pin
    tr._advance(np.array([40.0, 10.0]), 5e-3)
    assert not st.to_pin


def test_a_contact_counts_only_with_the_tip_in_the_view():
    """v1 counts a pin only once it is in view: the tracker counts a contact only with the
    tip's view angle (its kinematics) ``view_margin_rad`` inside the cone; before this a learned
    BC pressing a pin 0.3-2.5 deg outside the view was sent on to the next vessel."""
    half = math.radians(35.0)
    tr = TaskTracker(9.0, view_half_angle_rad=half)
    tr.reset(("red", "green", "blue", "yellow"))
    st = tr.state
    st.started, st.intersection, st.pin = True, np.array([10.0, 10.0]), np.array([60.0, 10.0])
    margin = tr.config.view_margin_rad
    tr.tip_view_angle_rad = half  # at the view's edge: outside by the margin
    tr._advance(np.array([59.0, 10.0]), 5e-3)
    assert st.to_pin
    tr.tip_view_angle_rad = half - margin - 1e-4
    tr._advance(np.array([59.0, 10.0]), 5e-3)
    assert not st.to_pin
    tr.reset(("red", "green", "blue", "yellow"))  # a pin never seen: the same rule
    st = tr.state
    st.started, st.intersection = True, np.array([10.0, 10.0])
    tr.tip_view_angle_rad = half + math.radians(1.0)
    tr._advance(np.array([40.0, 10.0]), 5e-3)
    assert st.to_pin
    tr.tip_view_angle_rad = math.nan  # no angle given: no contact counts
    tr._advance(np.array([40.0, 10.0]), 5e-3)
    assert st.to_pin
    no_view = TaskTracker(9.0)  # no view rule (v0): as before
    no_view.reset(("red",))
    no_view.state.started, no_view.state.intersection = True, np.array([10.0, 10.0])
    no_view._advance(np.array([40.0, 10.0]), 5e-3)
    assert not no_view.state.to_pin


def test_the_vision_step_s_tip_view_angle_is_the_trial_s():
    """The vision step's tip angle (kinematics in {S}, the camera's registration) equals the
    trial's own view angle of the tip's world position (sherlearn.env.layout.polar_angle)."""
    from sherlearn.env.layout import polar_angle

    env = make_env(version="v1")
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, *_ = env.step(rng.uniform(-1, 1, 12).astype(np.float32) * 2e-3)
    pair = env.backend.observe()
    want = polar_angle(env.backend.truth().tip_world["right"])
    assert env.vision.tip_view_angle(pair) == pytest.approx(want, abs=1e-6)
    assert env.vision.tracker.view_half_angle_rad == pytest.approx(math.radians(35.0))
    env.close()
