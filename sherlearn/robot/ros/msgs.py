"""Message mapping between ROS messages and sherlearn's SI values, both ways.

The readers use attribute access only, so they work on rospy's generated classes and on the
messages that ``rosbags`` deserializes from ROS 1 bags, ROS 2 bags and MCAP files alike. The
writers (``make_*``) need rospy's classes and import them on first use.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.robot import quat_to_rot as quat_to_rot_wxyz
from sherlearn.robot import quat_wxyz
from sherlearn.robot.ros.config import ArmTopics

Array = NDArray[np.float64]


def msg_class(type_name: str) -> Any:
    """``"geometry_msgs/Vector3"`` -> rospy's generated class (imports rospy's packages)."""
    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


# ------------------------------------------------------------------ rotations
def quat_to_rot(x: float, y: float, z: float, w: float) -> Array:
    """Quaternion (x, y, z, w) as ROS orders it -> (3, 3) rotation (sherlearn.robot.quat_to_rot)."""
    return quat_to_rot_wxyz(np.array([w, x, y, z]))


def rot_to_quat(r: Array) -> tuple[float, float, float, float]:
    """(3, 3) rotation -> (x, y, z, w), w >= 0, as ROS orders it (sherlearn.robot.quat_wxyz)."""
    w, x, y, z = quat_wxyz(np.asarray(r, dtype=float))
    return float(x), float(y), float(z), float(w)


# ------------------------------------------------------------------ readers (any message object)
def read_pose(msg: Any, topics: ArmTopics) -> Array:
    """Pose message -> (4, 4) tip frame in the base frame [m]."""
    if topics.pose_type.endswith("TransformStamped"):
        msg = msg.transform
    elif topics.pose_type.endswith("PoseStamped"):
        msg = msg.pose
    if topics.pose_type.endswith(("Transform", "TransformStamped")):
        p, q = msg.translation, msg.rotation
    else:
        p, q = msg.position, msg.orientation
    g = np.eye(4)
    g[:3, :3] = quat_to_rot(q.x, q.y, q.z, q.w)
    g[:3, 3] = np.array([p.x, p.y, p.z]) * topics.length_scale_m
    return g


def read_force(msg: Any, topics: ArmTopics) -> Array:
    """Force message -> its raw values (message units; see :func:`split_sclera`)."""
    ft = topics.force_type
    if ft == "std_msgs/Float64MultiArray":
        return np.asarray(msg.data, dtype=float)
    if ft == "geometry_msgs/Vector3Stamped":
        msg = msg.vector
    elif ft == "geometry_msgs/WrenchStamped":
        msg = msg.wrench.force
    return np.array([msg.x, msg.y, msg.z], dtype=float)


def split_sclera(values: Array, topics: ArmTopics) -> tuple[Array, float]:
    """Raw sclera-force values -> ((2,) F_x, F_y [N], insertion depth [m] or NaN).

    A Float64MultiArray may carry the insertion depth as its third value.
    """
    f = np.full(2, math.nan)
    f[: min(2, values.size)] = values[:2] * topics.force_scale_n
    depth = math.nan
    if topics.force_type == "std_msgs/Float64MultiArray" and values.size > 2:
        depth = float(values[2]) * topics.depth_scale_m
    return f, depth


def split_tip(values: Array, topics: ArmTopics) -> Array:
    """Raw tip-force values -> (3,) [N] (missing components NaN)."""
    out = np.full(3, math.nan)
    out[: min(3, values.size)] = values[:3] * topics.force_scale_n
    return out


def read_joints(msg: Any, topics: ArmTopics) -> tuple[Array, Array]:
    """JointState -> (q (5,), qd (5,)) [m, rad, m/s, rad/s]; by name, else in order."""
    names = list(msg.name)
    idx = ([names.index(n) for n in topics.joint_names]
           if names and all(n in names for n in topics.joint_names) else list(range(5)))
    pos = np.asarray(msg.position, dtype=float)
    vel = np.asarray(msg.velocity, dtype=float)
    q = pos[idx] if pos.size > max(idx) else np.full(5, math.nan)
    qd = vel[idx] if vel.size > max(idx) else np.full(5, math.nan)
    return q, qd


def read_command(linear: Any, angular: Any | None, topics: ArmTopics) -> Array:
    """Command message(s) -> (6,) twist [m/s, rad/s] in ``topics.command_frame`` axes."""
    if topics.command_type == "vector3_pair":
        lin, ang = linear, angular
    else:
        tw = linear.twist if topics.command_type.endswith("Stamped") else linear
        lin, ang = tw.linear, tw.angular
    v = np.array([lin.x, lin.y, lin.z]) * topics.length_scale_m
    w = (np.zeros(3) if ang is None else np.array([ang.x, ang.y, ang.z])) * topics.angular_scale_radps
    return np.concatenate([v, w])


# ------------------------------------------------------------------ frames
def body_to_command(twist_b: Array, rot_sb: Array, topics: ArmTopics) -> Array:
    """Body twist (6,) in {B} -> the twist in the command frame of ``topics``."""
    if topics.command_frame == "body":
        return twist_b
    return np.concatenate([rot_sb @ twist_b[:3], rot_sb @ twist_b[3:]])


def command_to_body(twist_c: Array, rot_sb: Array, topics: ArmTopics) -> Array:
    if topics.command_frame == "body":
        return twist_c
    return np.concatenate([rot_sb.T @ twist_c[:3], rot_sb.T @ twist_c[3:]])


# ------------------------------------------------------------------ writers (rospy classes)
def make_command(twist_c: Array, topics: ArmTopics) -> list[tuple[str, Any]]:
    """(6,) twist [m/s, rad/s] in command axes -> [(topic, message), ...] to publish."""
    v = twist_c[:3] / topics.length_scale_m
    w = twist_c[3:] / topics.angular_scale_radps
    if topics.command_type == "vector3_pair":
        vec = msg_class("geometry_msgs/Vector3")
        return [(topics.linear_cmd, vec(*map(float, v))), (topics.angular_cmd, vec(*map(float, w)))]
    tw = msg_class("geometry_msgs/Twist")()
    tw.linear.x, tw.linear.y, tw.linear.z = map(float, v)
    tw.angular.x, tw.angular.y, tw.angular.z = map(float, w)
    if topics.command_type.endswith("Stamped"):
        st = msg_class("geometry_msgs/TwistStamped")()
        st.twist = tw
        return [(topics.linear_cmd, st)]
    return [(topics.linear_cmd, tw)]


def command_types(topics: ArmTopics) -> dict[str, str]:
    """Command topic -> message type name."""
    if topics.command_type == "vector3_pair":
        return {topics.linear_cmd: "geometry_msgs/Vector3",
                topics.angular_cmd: "geometry_msgs/Vector3"}
    return {topics.linear_cmd: topics.command_type}


def make_pose(g: Array, topics: ArmTopics) -> Any:
    """(4, 4) [m] -> a pose message of ``topics.pose_type`` in its units."""
    x, y, z, w = rot_to_quat(g[:3, :3])
    p = g[:3, 3] / topics.length_scale_m
    cls = msg_class(topics.pose_type)
    msg = cls()
    inner = msg.transform if topics.pose_type.endswith("TransformStamped") else (
        msg.pose if topics.pose_type.endswith("PoseStamped") else msg)
    if topics.pose_type.endswith(("Transform", "TransformStamped")):
        pos, rot = inner.translation, inner.rotation
    else:
        pos, rot = inner.position, inner.orientation
    pos.x, pos.y, pos.z = map(float, p)
    rot.x, rot.y, rot.z, rot.w = x, y, z, w
    return msg


def make_force(values_n: Array, topics: ArmTopics, depth_m: float | None = None) -> Any:
    """Force values [N] (+ depth [m] for Float64MultiArray) -> a message of force_type."""
    cls = msg_class(topics.force_type)
    msg = cls()
    if topics.force_type == "std_msgs/Float64MultiArray":
        data = [float(v) / topics.force_scale_n for v in values_n]
        if depth_m is not None:
            data.append(float(depth_m) / topics.depth_scale_m)
        msg.data = data
        return msg
    vec = np.zeros(3)
    vec[: min(3, len(values_n))] = values_n[:3]
    target = msg.vector if topics.force_type.endswith("Vector3Stamped") else (
        msg.wrench.force if topics.force_type.endswith("WrenchStamped") else msg)
    target.x, target.y, target.z = map(float, vec)
    return msg


def make_joints(q: Array, qd: Array, topics: ArmTopics) -> Any:
    msg = msg_class("sensor_msgs/JointState")()
    msg.name = list(topics.joint_names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qd]
    return msg


# ------------------------------------------------------------------ images (sensor_msgs/Image)
IMAGE_ENCODINGS = {"rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)),
                   "bgra8": (4, (2, 1, 0)), "mono8": (1, (0, 0, 0))}
"""Encodings :func:`read_image` takes: channels per pixel and the source channels of R, G, B."""


def read_image(msg: Any) -> NDArray[np.uint8]:
    """sensor_msgs/Image -> (H, W, 3) uint8 RGB (a copy; row padding in ``step`` dropped).

    Raises:
        ValueError: an encoding outside :data:`IMAGE_ENCODINGS`, or data shorter than
            ``height * step`` (one line each, naming what the camera driver should publish).
    """
    enc = str(msg.encoding).lower()
    if enc not in IMAGE_ENCODINGS:
        raise ValueError(f"image encoding {msg.encoding!r}; sherlearn reads "
                         f"{', '.join(IMAGE_ENCODINGS)}: set the camera driver's encoding")
    ch, rgb = IMAGE_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if step < w * ch or raw.size < h * step:
        raise ValueError(f"a {w}x{h} {enc} image needs {h} rows of at least {w * ch} bytes; "
                         f"got step {step} and {raw.size} bytes")
    rows = raw[: h * step].reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    return np.ascontiguousarray(rows[:, :, list(rgb)])


def make_image(frame: NDArray[np.uint8], stamp: Any = None, frame_id: str = "microscope") -> Any:
    """(H, W, 3) uint8 RGB -> sensor_msgs/Image, rgb8 (``stamp``: a rospy Time, or none)."""
    img = np.ascontiguousarray(frame, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"make_image takes (H, W, 3) uint8 frames, got shape {img.shape}")
    msg = msg_class("sensor_msgs/Image")()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(img.shape[0]), int(img.shape[1])
    msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, 3 * int(img.shape[1])
    msg.data = img.tobytes()
    return msg


def resize_nearest(frame: NDArray[np.uint8], height: int, width: int) -> NDArray[np.uint8]:
    """Nearest-neighbour resize of an (H, W, C) image (the pixel whose centre is nearest)."""
    h, w = frame.shape[:2]
    if (h, w) == (height, width):
        return frame
    rows = np.minimum(((np.arange(height) + 0.5) * h / height).astype(int), h - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * w / width).astype(int), w - 1)
    return np.ascontiguousarray(frame[rows[:, None], cols[None, :]])
