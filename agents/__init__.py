"""Agents for RotaryPendulumExtensible-v0: LQR designs, the paper's self-tuning LQR and
learned policies, all behind ``agents.base.Agent``; ``make_agent(name)`` builds one by name."""

from agents.base import Agent
from agents.registry import AGENTS, make_agent

__all__ = ["AGENTS", "Agent", "make_agent"]
