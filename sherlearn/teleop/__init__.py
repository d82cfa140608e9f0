"""Operators: scripted surgeon, simulated BMAT/BMAC operators, real input devices.

Every source yields the nominal 12-D twist; nothing here reaches a robot except through the
safety layer.
"""
