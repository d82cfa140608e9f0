"""Trainers: a recorded dataset (or the environment behind the shield) in, a policy
checkpoint out; :mod:`sherlearn.policies` loads and runs what they write.

    dataset --data.load_columns--> Columns --bc / lerobot learners--> loop.fit --> checkpoint
    environment (shield in its step) --shield wrappers--> SB3 SAC / PPO (rl.train_rl) --> checkpoint

- :mod:`sherlearn.train.config`: the settings (TrainConfig, RLConfig, per-kind defaults).
- :mod:`sherlearn.train.data`: a dataset's columns in memory and their windows.
- :mod:`sherlearn.train.loop`: the supervised loop shared by bc, act and diffusion.
- :mod:`sherlearn.train.bc`, :mod:`sherlearn.train.lerobot`: the learners.
- :mod:`sherlearn.train.supervised`: ``train_supervised``, the supervised entry point (inputs
  without the simulator's waypoint unless ``--privileged``: :mod:`sherlearn.policies.inputs`).
- :mod:`sherlearn.train.open_loop`: the held-out episodes' action error per chunk slot.
- :mod:`sherlearn.train.rl`, :mod:`~sherlearn.train.shield`, :mod:`~sherlearn.train.rl_state`:
  RL behind the shield, what the shield did, the training state without pickles.

Importing this package (and :mod:`sherlearn.train.config`) imports neither torch nor lerobot.
"""
