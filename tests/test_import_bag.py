"""Bags written with rosbags (ROS 1 .bag, ROS 2 in MCAP) import with the recorded features."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sherlearn.errors import DatasetError
from sherlearn.features import lerobot_features
from sherlearn.importers import TopicMap, import_paths, read_bag
from sherlearn.robot.ros.config import default_topics

N = 60  # messages per topic, 100 Hz
DT_NS = 10_000_000


def _types(store: str):  # noqa: ANN202
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if store == "ros1" else Stores.ROS2_HUMBLE)


def _header(ts, store: str, k: int):  # noqa: ANN001, ANN202
    t = ts.types["builtin_interfaces/msg/Time"](sec=k // 100, nanosec=(k % 100) * DT_NS)
    if store == "ros1":
        return ts.types["std_msgs/msg/Header"](seq=k, stamp=t, frame_id="")
    return ts.types["std_msgs/msg/Header"](stamp=t, frame_id="")


def truth(k: int) -> dict[str, np.ndarray]:
    """What the bag holds at message k, in SI."""
    return {
        "q": np.array([1e-3 * k, -2e-3, 3e-3, 0.01 * k, -0.02]),
        "qd": np.array([1e-3, 0, 0, 0.01, 0]),
        "p": np.array([0.001, 0.002 * k, -0.01]),
        "f": np.array([0.001 * k, -0.0005 * k]),
        "depth": 0.012,
        "tip": np.array([0.001, 0.002, 0.003]),
        "v": np.array([1e-3, 0, -1e-3]),
        "w": np.array([0, 0.1, 0]),
    }


def write_bag(path: Path, store: str) -> None:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    ts = _types(store)
    T = ts.types
    ser = ts.serialize_ros1 if store == "ros1" else ts.serialize_cdr
    writer = Writer1(path) if store == "ros1" else Writer2(path, version=9,
                                                          storage_plugin=StoragePlugin.MCAP)
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    with writer as w:
        conns: dict[str, object] = {}

        def put(topic: str, msgtype: str, msg: object, k: int) -> None:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], 1_000_000_000 + k * DT_NS, ser(msg, msgtype))

        for k in range(N):
            s = truth(k)
            for t in default_topics().values():
                put(t.joints, "sensor_msgs/msg/JointState", T["sensor_msgs/msg/JointState"](
                    header=_header(ts, store, k), name=["x", "y", "z", "yaw", "pitch"],
                    position=s["q"], velocity=s["qd"], effort=np.zeros(0)), k)
                tr = T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](*(s["p"] * 1e3)),
                    rotation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0))
                put(t.pose, "geometry_msgs/msg/Transform", tr, k)
                arr = T["std_msgs/msg/Float64MultiArray"]
                put(t.sclera_force, "std_msgs/msg/Float64MultiArray",
                    arr(layout=layout, data=np.array([*(s["f"] * 1e3), s["depth"] * 1e3])), k)
                put(t.tip_force, "std_msgs/msg/Float64MultiArray",
                    arr(layout=layout, data=s["tip"] * 1e3), k)
                v3 = T["geometry_msgs/msg/Vector3"]
                put(t.linear_cmd, "geometry_msgs/msg/Vector3", v3(*(s["v"] * 1e3)), k)
                put(t.angular_cmd, "geometry_msgs/msg/Vector3", v3(*s["w"]), k)
            task = {"task": "follow the vessels red, green, blue, yellow", "is_pin": 0.0,
                    "progress": k / N, "target_rel_m": [0.001, 0.0, 0.0]}
            put("/sherlearn/task", "std_msgs/msg/String",
                T["std_msgs/msg/String"](data=json.dumps(task)), k)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("bags")
    write_bag(d / "session.bag", "ros1")
    write_bag(d / "session_ros2", "ros2")
    mcap = next((d / "session_ros2").glob("*.mcap"))
    return d / "session.bag", mcap


def test_ros1_and_ros2_mcap_hold_the_same_episode(bags: tuple[Path, Path]) -> None:
    ros1, mcap = bags
    a, b = read_bag(ros1), read_bag(mcap)
    assert a.length == b.length == N
    for key in a.frames:
        np.testing.assert_array_equal(a.frames[key], b.frames[key], err_msg=key)
    assert a.condition["arms"] == ["right", "left"]
    assert a.task.startswith("follow the vessels")


def test_bag_values_are_mapped_to_si(bags: tuple[Path, Path]) -> None:
    ep = read_bag(bags[0])
    k = 17
    s = truth(k)
    st = ep.frames["observation.state"][k]
    np.testing.assert_allclose(st[:5], s["q"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ep.frames["observation.sclera_force"][k],
                               [*s["f"], *s["f"]], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(ep.frames["observation.tip_pose"][k][:7],
                               [*s["p"], 1, 0, 0, 0], atol=1e-7)
    np.testing.assert_allclose(ep.frames["safety.applied_twist"][k][:6],
                               [*s["v"], *s["w"]], atol=1e-7)
    from sherlearn.features import state_index

    assert st[state_index("right_insertion_depth")] == pytest.approx(0.012)
    assert st[state_index("trial_progress")] == pytest.approx(k / N)
    assert np.all(np.isnan(ep.frames["action"]))  # the nominal command is not in the bag


def test_bags_import_into_a_dataset_with_the_recorded_features(bags: tuple[Path, Path],
                                                               tmp_path: Path) -> None:
    from sherlearn.record.dataset import load_dataset, read_conditions

    res = import_paths(list(bags), tmp_path / "ds")
    assert res.fps == 100 and len(res.episodes) == 2
    ds = load_dataset(tmp_path / "ds")
    feats = {k: v for k, v in ds.meta.features.items() if k in lerobot_features()}
    assert set(feats) == set(lerobot_features())
    assert [c["source"] for c in read_conditions(tmp_path / "ds").values()] == ["ros1_bag", "mcap"]


def test_a_bag_without_the_topics_says_which_it_expected(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    ts = _types("ros1")
    path = tmp_path / "other.bag"
    with Writer(path) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_ros1(ts.types["std_msgs/msg/String"](data="hi"),
                                        "std_msgs/msg/String"))
    with pytest.raises(DatasetError, match=r"/eye_robot/JointState.*--topic-map"):
        read_bag(path)


def test_topic_map_renames_topics(bags: tuple[Path, Path]) -> None:
    tmap = TopicMap.from_dict({"arms": {"left": {"joints": "/nowhere"}}, "fps": 50})
    ep = read_bag(bags[0], tmap, fps=tmap.fps)
    assert ep.condition["arms"] == ["right"]
    assert ep.length == math.floor(0.59 * 50) + 1
    assert np.all(np.isnan(ep.frames["observation.sclera_force"][:, 2:]))
