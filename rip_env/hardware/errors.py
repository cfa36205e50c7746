"""Exceptions of the hardware bridge.

Each names what was expected and what was found. Faults of the link or the device subclass
``HardwareError`` (a ``RuntimeError``) and, where one fits, the built-in that callers already
catch (``TimeoutError``, ``ConnectionError``); a refused handshake is also a ``ValueError``.
Which fault raises which exception, and which faults are recovered instead, is tabulated in
``docs/hardware.md``.
"""

from __future__ import annotations


class HardwareError(RuntimeError):
    """Base class: the link or the device failed; the motor has been commanded to zero."""


class HandshakeError(HardwareError):
    """The device did not answer the handshake, or answered with something else."""


class ProtocolVersionError(HandshakeError, ValueError):
    """The device speaks a protocol major version this host does not."""


class DeviceTimeoutError(HardwareError, TimeoutError):
    """No valid telemetry arrived within the read timeout (a silent device)."""


class UprightTimeoutError(DeviceTimeoutError):
    """``reset`` waited longer than its timeout for the pendulum to be placed (or to settle)."""


class DeviceResetError(HardwareError):
    """The device rebooted mid-run (new boot id or an unsolicited HELLO); call ``reset()``."""


class DeviceDisconnectedError(HardwareError, ConnectionError):
    """The port closed or failed (cable pulled, emulator gone)."""


class DeviceBusyError(HardwareError, ConnectionError):
    """The device (or serial port) is already in use by another host: a BUSY answer on TCP, or
    a port another process holds open exclusively."""


class DeviceFaultError(HardwareError):
    """The device latched a safety fault (watchdog, e-stop or arm limit) while enabled."""

    def __init__(self, message: str, flags: int, fault: int) -> None:
        super().__init__(message)
        self.flags = flags
        """Telemetry status bits at the fault (``rip_env.hardware.protocol.Flag``)."""
        self.fault = fault
        """Fault code (``rip_env.hardware.protocol.Fault``)."""


class WatchdogTrippedError(DeviceFaultError):
    """The device's watchdog cut the motor: no valid command reached it in time."""


class EStopError(DeviceFaultError):
    """The emergency stop is latched (the button, or the host's ``estop()``)."""


class BridgeClosedError(HardwareError):
    """The backend was used after ``close()``."""
