"""Operators: scripted surgeon, simulated BMAT/BMAC operators, real input devices.

Every source yields the nominal 12-D twist; nothing here reaches a robot except through the
safety layer.

- :mod:`~sherlearn.teleop.scripted`: the deterministic demonstrator.
- :mod:`~sherlearn.teleop.bmat`: haptic device -> {B} -> K (teleoperation), clutching, pedal.
- :mod:`~sherlearn.teleop.bmac`: handle wrench -> admittance (cooperative), pedal.
- :mod:`~sherlearn.teleop.operators`: ``make_operator(mode, posture, seed)``, simulated surgeons.
- :mod:`~sherlearn.teleop.tremor`: 6-12 Hz physiological tremor.
- :mod:`~sherlearn.teleop.devices`: keyboard, SpaceMouse, gamepad, PHANTOM, network stream.
- :mod:`~sherlearn.teleop.session`: the interactive loop behind ``sherlearn teleop``.
"""
