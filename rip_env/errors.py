"""Exceptions raised by the package.

Each subclasses a built-in so that callers can catch the familiar type; the message
always says what was expected and what was found.
"""

from __future__ import annotations


class InvalidParameterError(ValueError):
    """A physical or sensor parameter is impossible (negative mass, zero torque constant, ...)."""


class InvalidActionError(ValueError):
    """An action has the wrong shape, is not finite, or is not numeric."""


class InvalidOptionError(ValueError):
    """A ``reset`` option or constructor argument is unknown or ill-typed."""
