"""sherlearn as lerobot plugins: the SHER pair as a lerobot Robot (every action through the safety
layer), sherlearn's operators as Teleoperators, the trial as an EnvConfig; and lerobot's own
``lerobot-teleoperate``, ``-record``, ``-replay`` and ``-eval`` on the simulated pair, each run
as a subprocess (offline, CPU) that finds the plugins the way lerobot does: by the installed
distributions' names, with no ``--*.discover_packages_path``."""

import importlib.metadata
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("lerobot")

from lerobot.envs.configs import EnvConfig  # noqa: E402
from lerobot.robots import RobotConfig, make_robot_from_config  # noqa: E402
from lerobot.teleoperators import TeleoperatorConfig, make_teleoperator_from_config  # noqa: E402

import lerobot_env_sher  # noqa: E402, F401 - registers --env.type=sher
import lerobot_robot_sher  # noqa: E402, F401 - registers --robot.type=sher_sim / sher_ros
import lerobot_teleoperator_sher  # noqa: E402, F401 - registers --teleop.type=sher_*
from sherlearn.errors import ConfigError, SafetyBypassError  # noqa: E402
from sherlearn.features import state_index  # noqa: E402
from sherlearn.lerobot_plugins.flat import (  # noqa: E402
    ACTION_NAMES,
    flatten,
    observation_names,
    unflatten,
)
from sherlearn.robot.sim.pair import SimPair  # noqa: E402
from sherlearn.safety import Fault, SafetyLayer  # noqa: E402
from sherlearn.safety.command import SafeCommand  # noqa: E402

PLUGINS = ("lerobot_robot_sher", "lerobot_teleoperator_sher", "lerobot_env_sher")
BIN = Path(sys.executable).parent
SUMMARY = re.compile(r"sherlearn sher_(?:sim|ros): (\d+) actions through the safety layer; ticks with a fault: right (\d+), "
                     r"left (\d+); right tip path ([0-9.]+) mm")


# ------------------------------------------------------------------ helpers
CALIBRATION = Path(tempfile.gettempdir()) / "sherlearn-test-calibration"
"""lerobot makes a calibration folder per device (the SHER pair needs none): not in ~/.cache."""


def robot(**kw):
    return make_robot_from_config(RobotConfig.get_choice_class("sher_sim")(
        calibration_dir=CALIBRATION, **kw))


def scripted(**kw):
    return make_teleoperator_from_config(TeleoperatorConfig.get_choice_class("sher_scripted")(
        calibration_dir=CALIBRATION, **kw))


@pytest.fixture
def pair():
    r = robot()
    r.connect()
    yield r
    r.disconnect()


def zero_action() -> dict[str, float]:
    return dict.fromkeys(ACTION_NAMES, 0.0)


@pytest.fixture(scope="module")
def cli_env(tmp_path_factory):
    home = tmp_path_factory.mktemp("hf")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HOME": str(home),
           "HF_LEROBOT_HOME": str(home / "lerobot"), "MUJOCO_GL": "egl",
           "OMP_NUM_THREADS": "1", "TQDM_DISABLE": "1"}
    env.pop("PYTHONPATH", None)  # the plugins must come from the installation
    return env


def lerobot_cli(name: str, env: dict[str, str], cwd: Path, *args: str) -> tuple[str, float]:
    t0 = time.perf_counter()
    proc = subprocess.run([str(BIN / name), *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=300)
    wall = time.perf_counter() - t0
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{out[-4000:]}"
    print(f"{name}: {wall:.1f} s")
    return out, wall


def summary(out: str) -> tuple[int, int, int, float]:
    found = SUMMARY.findall(out)
    assert len(found) == 1, f"no robot summary in the output:\n{out[-3000:]}"
    n, fr, fl, path = found[0]
    return int(n), int(fr), int(fl), float(path)


# ------------------------------------------------------------------ installation
def test_plugin_distributions_are_installed_under_the_names_lerobot_looks_for() -> None:
    # lerobot.utils.import_utils.register_third_party_plugins imports each installed
    # distribution whose name starts with lerobot_robot_ / _teleoperator_ / _env_
    names = {d.metadata["Name"] for d in importlib.metadata.distributions()}
    missing = [p for p in PLUGINS if p not in names]
    assert not missing, (f"not installed: {missing}; run bash scripts/setup.sh or pip install "
                         "--no-deps " + " ".join(f"./plugins/{p}" for p in missing))
    for p in PLUGINS:
        assert Path(__import__(p).__file__).parent.parent == Path(__file__).parents[1]


def test_the_plugin_packages_are_lint_and_type_clean() -> None:
    # tests/test_code_quality.py checks sherlearn, tests and benchmarks; these sit beside them
    root = Path(__file__).parents[1]
    for tool in (("ruff", "check"), ("mypy",)):
        res = subprocess.run([sys.executable, "-m", *tool, *PLUGINS], cwd=root,
                             capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, res.stdout + res.stderr


def test_configs_are_registered_with_lerobot() -> None:
    assert {"sher_sim", "sher_ros"} <= set(RobotConfig.get_known_choices())
    assert {"sher_scripted", "sher_device"} <= set(TeleoperatorConfig.get_known_choices())
    assert "sher" in EnvConfig.get_known_choices()
    with pytest.raises(ConfigError, match="unknown safety mode .nope."):
        RobotConfig.get_choice_class("sher_sim")(safety="nope")
    with pytest.raises(ConfigError, match="keyboard needs the viewer"):
        TeleoperatorConfig.get_choice_class("sher_device")(device="keyboard")
    with pytest.raises(ConfigError, match="env.fps must be 100"):
        EnvConfig.get_choice_class("sher")(fps=30).create_envs(1)


# ------------------------------------------------------------------ the robot: no bypass
def test_every_send_action_is_one_safety_tick_and_one_servo_step(pair, monkeypatch) -> None:
    seen = {"tick": 0, "drive": 0}
    tick, drive = SafetyLayer.tick, SimPair._drive

    def counting_tick(self, *a, **k):
        seen["tick"] += 1
        return tick(self, *a, **k)

    def counting_drive(self, qd):
        seen["drive"] += 1
        return drive(self, qd)

    monkeypatch.setattr(SafetyLayer, "tick", counting_tick)
    monkeypatch.setattr(SimPair, "_drive", counting_drive)
    teleop = scripted()
    teleop.connect()
    for _ in range(30):
        pair.get_observation()
        pair.send_action(teleop.get_action())
    hostile = [{**zero_action(), "right_vx": math.nan}, {"right_vx": 1.0}, {"joint_0": 1.0},
               {**zero_action(), "left_wz": "fast"}, {**zero_action(), "right_vz": 1e6}, None]
    for action in hostile:
        pair.send_action(action)
    assert seen == {"tick": 36, "drive": 36}


@pytest.mark.parametrize(("action", "faulted"), [
    ({"right_vx": math.nan}, {"right"}),
    ({"left_wy": math.inf}, {"left"}),
    ({"right_vz": 5.0}, {"right"}),  # 5 m/s: past SafetyConfig.max_command, not a command
    ({"left_vx": "1e-3"}, set()),  # a numeric string is a number
    ({"left_vx": "fast"}, {"left"}),
    ({"drop": "right_vx"}, {"right"}),  # a missing entry
    ({"extra": 0.0}, {"right", "left"}),  # a name the SHER pair does not have
])
def test_a_hostile_action_brakes_the_arm_and_is_reported(pair, action, faulted) -> None:
    teleop = scripted()
    teleop.connect()
    for _ in range(20):  # moving, so that braking is visible
        pair.get_observation()
        pair.send_action(teleop.get_action())
    moving = {a: np.abs(pair.last_report[a].joint_velocity).max() for a in ("right", "left")}
    act = teleop.get_action()
    for k, v in action.items():
        if k == "drop":
            act.pop(v)
        else:
            act[k] = v
    sent = pair.send_action(act)
    rep = pair.last_report
    for arm in ("right", "left"):
        if arm in faulted:
            assert rep[arm].fault is Fault.BAD_COMMAND, (arm, rep[arm])
            qd = np.abs(rep[arm].joint_velocity).max()
            assert qd < 0.5 * moving[arm] + 1e-6, (arm, qd, moving[arm])  # braking
        else:
            assert rep[arm].fault is Fault.OK, (arm, rep[arm])
    assert set(sent) == set(ACTION_NAMES) and all(math.isfinite(v) for v in sent.values())
    obs = pair.get_observation()  # the next observation says what the safety layer did
    for arm in ("right", "left"):
        assert obs[f"safety.fault.{arm}"] == float(Fault.BAD_COMMAND if arm in faulted else 0)


def test_the_backend_takes_only_a_safe_command(pair) -> None:
    with pytest.raises(SafetyBypassError):
        pair.backend.apply({"right": np.ones(5), "left": np.ones(5)})
    with pytest.raises(SafetyBypassError):
        SafeCommand({"right": np.ones(5), "left": np.ones(5)}, 0.0, object())
    assert pair.backend.sim.time_s == 0.0  # nothing moved the pair


def test_send_action_returns_the_applied_twist(pair) -> None:
    big = {**zero_action(), "right_vz": 0.5}  # 0.5 m/s: a command, far past the joint speeds
    sent = pair.send_action(big)
    rep = pair.last_report
    assert sent["right_vz"] == pytest.approx(rep.right.applied_twist[2])
    assert 0.0 < sent["right_vz"] < 0.05  # the QP held it to the joint speed limits


# ------------------------------------------------------------------ observation and teleop
def test_observation_is_lerobots_flat_layout_of_sherlearns_features(pair) -> None:
    obs = pair.get_observation()
    assert list(obs) == list(pair.observation_features) == list(observation_names())
    assert all(isinstance(v, float) for v in obs.values())
    sher = pair.sher_observation()
    back = unflatten(obs)
    for key, value in sher.items():
        np.testing.assert_array_equal(back[key], value)
    assert flatten(back, None) == {k: v for k, v in obs.items() if not k.startswith("safety.")}
    depth = sher["observation.state"][state_index("right_insertion_depth")]
    assert obs["right_insertion_depth"] == pytest.approx(float(depth)) and depth > 1e-3
    assert not math.isnan(obs["target_dx"])  # the simulated trial's target is observed


def test_scripted_teleop_needs_a_sher_robot() -> None:
    teleop = scripted(robot_id="nobody")
    teleop.connect()
    with pytest.raises(ConfigError, match="--robot.type=sher_sim"):
        teleop.get_action()


def test_the_scripted_surgeon_teleoperator_moves_the_tip_towards_the_target(pair) -> None:
    teleop = scripted()
    teleop.connect()
    dist = []
    for _ in range(100):
        obs = pair.get_observation()
        dist.append(math.dist((0, 0, 0), (obs["target_dx"], obs["target_dy"], obs["target_dz"])))
        pair.send_action(teleop.get_action())
    assert dist[-1] < dist[0] - 1e-4  # 100 ticks at 2 mm/s: ~0.2 mm closer


def test_a_network_device_drives_the_robot_through_the_bmat_mapping(pair, monkeypatch) -> None:
    from sherlearn.teleop.devices.auth import KEY_ENV
    from sherlearn.teleop.devices.network import StreamSender

    key = "6f1c0e57a3b2d49088c1f2e3d4a5b6c7"
    monkeypatch.setenv(KEY_ENV, key)
    teleop = make_teleoperator_from_config(TeleoperatorConfig.get_choice_class("sher_device")(
        device="network", port=0, calibration_dir=CALIBRATION))
    teleop.connect()
    try:
        dev = teleop.operator.devices["right"]
        sender = StreamSender(*dev.address, key=key.encode())
        pair.get_observation()
        moved = 0.0
        for k in range(40):
            sender.send("right", (0.0005 * k, 0.0, 0.0))  # 5 cm/s of stylus, clutch engaged
            time.sleep(0.01)
            pair.get_observation()
            act = teleop.get_action()
            moved = max(moved, math.hypot(*(act[f"right_v{c}"] for c in "xyz")))
            assert all(act[f"left_{c}"] == 0.0 for c in ("vx", "vy", "vz"))  # no left stream
            pair.send_action(act)
        sender.close()
    finally:
        teleop.disconnect()
    assert moved > 1e-4, teleop.operator


# ------------------------------------------------------------------ the env for lerobot-eval
def test_the_eval_env_routes_every_step_through_the_safety_layer(monkeypatch) -> None:
    seen = {"tick": 0}
    tick = SafetyLayer.tick

    def counting_tick(self, *a, **k):
        seen["tick"] += 1
        return tick(self, *a, **k)

    monkeypatch.setattr(SafetyLayer, "tick", counting_tick)
    cfg = EnvConfig.get_choice_class("sher")(episode_length=5, render=False)
    vec = cfg.create_envs(n_envs=2)["sher"][0]
    obs, _ = vec.reset(seed=[0, 1])
    assert set(obs) == set(cfg.features) - {"action"}
    assert {cfg.features_map[k] for k in obs} == {
        "observation.state", "observation.sclera_force", "observation.tip_force",
        "observation.joint_velocity", "observation.tip_pose", "observation.handle_wrench",
        "observation.pedal", "observation.environment_state"}
    np.testing.assert_array_equal(obs["environment_state"], obs["sclera_force"])
    for _ in range(5):
        obs, reward, term, trunc, info = vec.step(np.zeros((2, 12), dtype=np.float32))
    assert trunc.all() and "is_success" in info.get("final_info", info)
    assert seen["tick"] == 10
    assert vec.call("task_description")[0].startswith("follow")
    vec.close()


# ------------------------------------------------------------------ lerobot's CLIs
TELEOP_S = 1.5
EPISODE_S = 1.5


def test_lerobot_teleoperate_drives_the_simulated_pair(cli_env, tmp_path) -> None:
    out, wall = lerobot_cli("lerobot-teleoperate", cli_env, tmp_path,
                            "--robot.type=sher_sim", "--teleop.type=sher_scripted", "--fps=100",
                            f"--teleop_time_s={TELEOP_S}")
    n, fault_r, fault_l, path_mm = summary(out)
    assert 0.5 * TELEOP_S * 100 <= n <= TELEOP_S * 100 + 2  # ~100 Hz, each through the safety layer
    assert (fault_r, fault_l) == (0, 0)
    assert path_mm > 0.2 * n / 100 * 2  # the scripted surgeon's 2 mm/s, with margin


@pytest.mark.skipif(
    shutil.which("roscore") is None
    or subprocess.run([sys.executable, "-c", "import rospy"], capture_output=True).returncode,
    reason="ROS 1 not installed (bash scripts/ros_setup.sh)")
def test_lerobot_teleoperate_drives_the_ros_pair_through_the_stand_in(cli_env, tmp_path) -> None:
    from test_ros_live import World  # roscore + `sherlearn standin` (the MuJoCo pair over ROS)

    world = World(tmp_path)
    try:
        env = {**cli_env, **world.env}
        env.pop("ROS_MASTER_URI", None)  # the master comes from --robot.master_uri
        out, wall = lerobot_cli("lerobot-teleoperate", env, tmp_path, "--robot.type=sher_ros",
                                f"--robot.master_uri={world.core.uri}",
                                "--teleop.type=sher_scripted", "--fps=100",
                                f"--teleop_time_s={TELEOP_S}")
    finally:
        world.close()
    n, fault_r, fault_l, path_mm = summary(out)
    assert n >= 20 and (fault_r, fault_l) == (0, 0)  # the stand-in's readings come at 50-100 Hz
    assert path_mm > 0.2  # the stand-in's pair moved, commanded through the signed ROS link
    assert re.search(rf"sherlearn ros: {n} commands", out), out[-2000:]


@pytest.fixture(scope="module")
def recorded(cli_env, tmp_path_factory):
    cwd = tmp_path_factory.mktemp("record")
    root = cwd / "demo"
    out, wall = lerobot_cli(
        "lerobot-record", cli_env, cwd, "--robot.type=sher_sim", "--teleop.type=sher_scripted",
        "--dataset.repo_id=local/sher_demo", f"--dataset.root={root}",
        "--dataset.num_episodes=2", f"--dataset.episode_time_s={EPISODE_S}",
        "--dataset.reset_time_s=0", "--dataset.fps=100", "--dataset.single_task=follow the vessels",
        "--dataset.push_to_hub=false", "--dataset.video=false", "--play_sounds=false")
    return root, out, cwd


def test_lerobot_record_writes_a_dataset_of_the_simulated_pair(recorded) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, out, _ = recorded
    n, fault_r, fault_l, _ = summary(out)
    ds = LeRobotDataset("local/sher_demo", root=root)
    assert ds.num_episodes == 2 and ds.meta.robot_type == "sher_sim"
    assert n == ds.num_frames  # one safety tick per recorded frame
    assert ds.features["action"]["names"] == list(ACTION_NAMES)
    assert ds.features["observation.state"]["names"] == list(observation_names())
    act = np.stack([ds[i]["action"].numpy() for i in range(ds.num_frames)])
    names = ds.features["observation.state"]["names"]
    state = np.stack([ds[i]["observation.state"].numpy() for i in range(ds.num_frames)])
    # the action stored is the nominal twist; the safety layer's applied one is in the next
    # frame's observation
    applied = state[1:, [names.index(f"safety.applied_twist.right_{c}") for c in "vx vy vz".split()]]
    assert np.abs(act[:, 2]).max() > 1e-3  # the surgeon moves the right tip
    assert np.allclose(applied[:20], act[:-1][:20, :3], atol=2e-4)  # unconstrained at the start
    assert (fault_r, fault_l) == (0, 0)


def test_lerobot_replay_reproduces_the_recorded_episode(recorded, cli_env) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _, cwd = recorded
    out, wall = lerobot_cli("lerobot-replay", cli_env, cwd, "--robot.type=sher_sim",
                            "--dataset.repo_id=local/sher_demo", f"--dataset.root={root}",
                            "--dataset.episode=0", "--dataset.fps=100", "--play_sounds=false")
    n, _, _, path_mm = summary(out)
    ds = LeRobotDataset("local/sher_demo", root=root, episodes=[0])
    names = ds.features["observation.state"]["names"]
    tip = [names.index(f"right_tip_p{c}") for c in "xyz"]
    state = np.stack([ds[i]["observation.state"].numpy() for i in range(ds.num_frames)])
    recorded_mm = float(np.linalg.norm(np.diff(state[:, tip], axis=0), axis=1).sum() * 1e3)
    assert n == ds.num_frames
    # same seed, same actions, same safety layer: the same path (the summary has 0.01 mm)
    assert path_mm == pytest.approx(recorded_mm, abs=0.011)


def tiny_act_checkpoint(path: Path) -> None:
    """lerobot's ACT, trained 20 steps on 300 ticks of the scripted surgeon in the eval env."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    from sherlearn.lerobot_plugins.env import make_lerobot_env
    from sherlearn.teleop.scripted import ScriptedSurgeon

    torch.manual_seed(0)
    env, surgeon = make_lerobot_env("barrier", 300, 100, 32, 32, render=False), ScriptedSurgeon()
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(300):
        a = surgeon({f"observation.{k}": v for k, v in obs.items()})
        rows.append((obs["state"], obs["environment_state"], a))
        obs, *_ = env.step(a)
    S, E, A = (torch.tensor(np.array(x)) for x in zip(*rows, strict=True))

    def stats(x):
        return {"mean": x.mean(0), "std": x.std(0) + 1e-6, "min": x.min(0).values,
                "max": x.max(0).values}

    chunk = 10
    cfg = ACTConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (S.shape[1],)),
                        "observation.environment_state": PolicyFeature(FeatureType.ENV, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (12,))},
        chunk_size=chunk, n_action_steps=chunk, dim_model=32, n_heads=2, dim_feedforward=64,
        n_encoder_layers=1, n_decoder_layers=1, latent_dim=8, use_vae=False,
        pretrained_backbone_weights=None, device="cpu", push_to_hub=False)
    policy = ACTPolicy(cfg)
    pre, post = make_pre_post_processors(
        cfg, dataset_stats={"observation.state": stats(S), "observation.environment_state":
                            stats(E), "action": stats(A)})
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    for _ in range(20):
        idx = torch.randint(0, len(A) - chunk, (16,))
        batch = pre({"observation.state": S[idx], "observation.environment_state": E[idx],
                     "action": torch.stack([A[i:i + chunk] for i in idx]),
                     "action_is_pad": torch.zeros(16, chunk, dtype=torch.bool)})
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.save_pretrained(path)
    pre.save_pretrained(path)
    post.save_pretrained(path)


def test_lerobot_eval_rolls_a_policy_out_on_the_simulated_pair(cli_env, tmp_path) -> None:
    tiny_act_checkpoint(tmp_path / "act")
    steps = 100
    out, wall = lerobot_cli("lerobot-eval", cli_env, tmp_path, f"--policy.path={tmp_path / 'act'}",
                            "--policy.device=cpu", "--env.type=sher",
                            f"--env.episode_length={steps}", "--eval.n_episodes=2",
                            "--eval.batch_size=1", f"--output_dir={tmp_path / 'eval'}")
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 2
    rewards = info["per_task"][0]["metrics"]["sum_rewards"]
    # the env's reward is mm of progress towards the target: the 20-step ACT has learned the
    # surgeon's first approach (a policy that holds still scores ~0)
    assert all(r > 1.0 for r in rewards), rewards
    videos = [Path(p) for p in overall["video_paths"]]
    assert len(videos) == 2 and all(p.stat().st_size > 0 for p in videos)
