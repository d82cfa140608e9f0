"""sherlearn: learning from demonstration on a bimanual SHER pair with adaptive sclera force
control in the loop of every action.

Light on import: ``import sherlearn`` loads nothing heavy. See sherlearn.env, sherlearn.safety,
sherlearn.teleop, sherlearn.policies.
"""

__version__ = "0.1.0"
