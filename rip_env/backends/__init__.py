"""Backends: what sits behind the env's step (the simulated plant or a device on a wire)."""

from rip_env.backends.base import Backend, Limits, Measurement, Truth

__all__ = ["Backend", "Limits", "Measurement", "Truth"]
