"""Perception from the microscope: a pinhole camera registered to the robot, a colour detector
of the phantom's vessels and pins, and a tracker of the task's progress in image space.

numpy and scipy only (no simulator, no robot): the same code runs on simulated frames and on a
real microscope's. The environment's vision step (:mod:`sherlearn.env.vision`) feeds it and puts
its output in ``observation.vision`` (:data:`sherlearn.features.VISION_FEATURE`).
"""

from sherlearn.perception.camera import PinholeCamera
from sherlearn.perception.colour import COLOURS, TOOL, ColourDetector, ColourThresholds
from sherlearn.perception.tracker import TaskTracker, TrackerConfig

__all__ = ["COLOURS", "TOOL", "ColourDetector", "ColourThresholds", "PinholeCamera",
           "TaskTracker", "TrackerConfig"]
