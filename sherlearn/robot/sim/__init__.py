"""The simulated SHER pair: MuJoCo physics of both robots, the eye, its ports and the FBG tools
(:class:`~sherlearn.robot.sim.pair.SimPair`, a :class:`~sherlearn.robot.RobotBackend`)."""
