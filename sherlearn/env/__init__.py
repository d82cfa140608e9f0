"""The simulated SHER pair and the vessel-following environment.

Importing this package registers ``sherlearn/VesselFollowing-v0`` with gymnasium.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "sherlearn/VesselFollowing-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="sherlearn.env.vessel_env:VesselFollowingEnv")

__all__ = ["ENV_ID"]
