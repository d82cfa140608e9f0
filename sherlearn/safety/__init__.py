"""The safety layer: AFC (paper Eq. 6-10, Algorithm 1), a sclera-force barrier, the joint QP.

``import sherlearn.safety`` pulls in numpy, qpsolvers and sherlearn's kinematics only.
"""

from sherlearn.safety.afc import AfcConfig
from sherlearn.safety.command import SafeCommand, verify
from sherlearn.safety.layer import (
    ArmReport,
    ArmSafety,
    Fault,
    PairReport,
    SafetyConfig,
    SafetyLayer,
    SafetyMode,
)

__all__ = [
    "AfcConfig", "ArmReport", "ArmSafety", "Fault", "PairReport", "SafeCommand", "SafetyConfig",
    "SafetyLayer", "SafetyMode", "verify",
]
