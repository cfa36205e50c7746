"""Agents for RotaryPendulumExtensible-v0: LQR designs, the paper's self-tuning LQR and
learned policies, all behind ``agents.base.Agent``."""

from agents.base import Agent

__all__ = ["Agent"]
