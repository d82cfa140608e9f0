"""The safety layer: AFC (paper Eq. 6-10, Algorithm 1), a sclera-force barrier, the joint QP.

``import sherlearn.safety`` pulls in numpy, qpsolvers and sherlearn's kinematics only.

    config.py   SafetyMode, SafetyConfig (with afc.AfcConfig and guards.GuardConfig): what the
                caller hands the layer
    layer.py    SafetyLayer (both arms) over ArmSafety (one arm): nominal twist -> SafeCommand
    report.py   ArmReport, PairReport (the safety.* features), Fault
    command.py  SafeCommand, the only currency a robot backend accepts
"""

from sherlearn.safety.afc import AfcConfig
from sherlearn.safety.command import SafeCommand, verify
from sherlearn.safety.config import SafetyConfig, SafetyMode
from sherlearn.safety.guards import GuardConfig
from sherlearn.safety.layer import ArmSafety, SafetyLayer
from sherlearn.safety.report import ArmReport, Fault, PairReport

__all__ = [
    "AfcConfig", "ArmReport", "ArmSafety", "Fault", "GuardConfig", "PairReport", "SafeCommand",
    "SafetyConfig", "SafetyLayer", "SafetyMode", "verify",
]
