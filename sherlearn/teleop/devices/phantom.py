"""PHANTOM Omni / 3D Systems Touch through ``pyopenhaptics`` (OpenHaptics HD API).

Needs the ``pyopenhaptics`` package (imported as ``pyOpenHaptics``) *and* 3D Systems'
OpenHaptics libraries and Touch driver (``libHD.so``), which no package index ships. Neither is
required to install sherlearn; ``open()`` raises MissingDependencyError that says which part is
missing. A device that stops updating (driver stalled, cable out) gives no sample after
``stale_s``, so its arm holds and the reason says so.

The driver's servo loop (1 kHz) calls our callback, which stores the stylus transform
(OpenHaptics: column-major 4x4, millimetres) and buttons; ``read`` converts to metres and a
rotation matrix. Button 1 (the stylus' grey button) is the clutch: engaged while held. The
foot pedal of a PHANTOM session is the keyboard's or a USB pedal's; here ``pedal`` is 1 while
engaged unless ``pedal_source`` is given.

Written against pyOpenHaptics 1.0 (``hd.get_transform``, ``hd.get_buttons``,
``HapticDevice(device_name=..., callback=...)``); not tested on hardware in this repository.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import MissingDependencyError
from sherlearn.teleop.bmat import DeviceSample
from sherlearn.teleop.devices.base import DeviceError, DeviceReading

PIP = "pip install pyopenhaptics"
DRIVER = ("3D Systems OpenHaptics for Linux and the Touch device driver (libHD.so), from "
          "3D Systems' support site")


def load_openhaptics() -> tuple[Any, Any, Any]:
    """Import pyOpenHaptics' modules, or say exactly what is missing."""
    try:
        hd = importlib.import_module("pyOpenHaptics.hd")
        cb = importlib.import_module("pyOpenHaptics.hd_callback")
        dev = importlib.import_module("pyOpenHaptics.hd_device")
    except ModuleNotFoundError as err:
        if err.name and err.name.startswith("pyOpenHaptics"):
            raise MissingDependencyError(
                f"the PHANTOM/Touch device needs pyopenhaptics: {PIP}; it also needs {DRIVER}"
            ) from None
        raise
    except OSError as err:  # the package is there, its C library is not
        raise MissingDependencyError(
            f"pyopenhaptics is installed but the OpenHaptics driver is not ({err}); install "
            f"{DRIVER}") from None
    return hd, cb, dev


class PhantomDevice:
    """One PHANTOM/Touch stylus driving one arm."""

    name = "phantom"

    def __init__(self, arm: str = "right", device_name: str = "Default Device",
                 stale_s: float = 0.05,
                 pedal_source: Callable[[], float] | None = None) -> None:
        self.arms: tuple[str, ...] = (arm,)
        self.device_name = device_name
        self.stale_s = stale_s
        self.pedal_source = pedal_source
        self._lock = threading.Lock()
        self._transform: NDArray[np.float64] | None = None
        self._buttons = 0
        self._stamp = -np.inf
        self._device: Any = None

    def open(self) -> None:
        hd, cbmod, devmod = load_openhaptics()

        @cbmod.hd_callback  # type: ignore[untyped-decorator]
        def _servo() -> None:
            tf = np.array(hd.get_transform(), dtype=float)
            buttons = int(hd.get_buttons())
            with self._lock:
                self._transform, self._buttons, self._stamp = tf, buttons, time.monotonic()

        try:
            self._device = devmod.HapticDevice(device_name=self.device_name, callback=_servo)
        except Exception as err:  # noqa: BLE001 - the driver reports failures its own way
            raise DeviceError(f"cannot open PHANTOM {self.device_name!r}: {err} (is it plugged "
                              f"in and configured with Touch_Setup?)") from None

    def close(self) -> None:
        if self._device is not None and hasattr(self._device, "close"):
            self._device.close()
        self._device = None

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        arm = self.arms[0]
        with self._lock:
            tf, buttons, stamp = self._transform, self._buttons, self._stamp
        if tf is None:
            return {arm: DeviceReading(None, "PHANTOM: no update from the driver yet")}
        age = time.monotonic() - stamp
        if age > self.stale_s:
            return {arm: DeviceReading(None, f"PHANTOM: no update for {age * 1e3:.0f} ms "
                                             f"(bound {self.stale_s * 1e3:.0f} ms)")}
        m = tf.reshape(4, 4).T  # column-major -> row-major
        engaged = bool(buttons & 1)
        pedal = self.pedal_source() if self.pedal_source else (1.0 if engaged else 0.0)
        sample = DeviceSample(stamp, m[:3, 3] * 1e-3, m[:3, :3].copy(), engaged, float(pedal))
        return {arm: DeviceReading(sample, "")}
