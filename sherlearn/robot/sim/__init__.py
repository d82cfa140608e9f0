"""The simulated SHER pair: MuJoCo physics of both robots, the eye, its ports and the FBG tools
(:class:`~sherlearn.robot.sim.pair.SimPair`, a :class:`~sherlearn.robot.RobotBackend`; the hot
path's arithmetic compiled with numba in :mod:`~sherlearn.robot.sim.kernel`). It scores
nothing: the task of :mod:`sherlearn.env` scores the trial on its ground truth."""
