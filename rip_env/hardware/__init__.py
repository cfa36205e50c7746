"""Hardware bridge: wire protocol, framing, serial transport, device emulator and the env backend.

==================  ===============================================================
module              concept
==================  ===============================================================
``protocol``        frame layouts and version (``docs/protocol.md``)
``framing``         CRC-32 + COBS encoding and the stream decoder
``transport``       pyserial ``serial_for_url`` with bounded reads and writes
``emulator``        the device firmware over the simulated plant, in real time
``bridge``          ``HardwareBackend``, the env's backend (``docs/hardware.md``)
``log``             the per-step CSV log
``faults``          test support: the emulator process, a fault-injecting TCP proxy, and a
                    scripted in-process device
``corpus``          the seeded malformed-input corpus (tests)
``errors``          the exceptions of the bridge
==================  ===============================================================

Needs the ``hardware`` extra (``pip install rip-env[hardware]``: pyserial, cobs).
"""

from rip_env.hardware.errors import (
    BridgeClosedError,
    DeviceBusyError,
    DeviceDisconnectedError,
    DeviceFaultError,
    DeviceResetError,
    DeviceTimeoutError,
    EStopError,
    HandshakeError,
    HardwareError,
    ProtocolVersionError,
    UprightTimeoutError,
    WatchdogTrippedError,
)

__all__ = [
    "BridgeClosedError",
    "DeviceBusyError",
    "DeviceDisconnectedError",
    "DeviceFaultError",
    "DeviceResetError",
    "DeviceTimeoutError",
    "EStopError",
    "HandshakeError",
    "HardwareError",
    "ProtocolVersionError",
    "UprightTimeoutError",
    "WatchdogTrippedError",
]
