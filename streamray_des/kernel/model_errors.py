"""Errors raised by the modelling kernel when a model is wired or behaves wrongly.

These are bugs in a model (or its wiring), not bad user input, so they are not
`BadInputError`s: the command line reports them as internal errors (exit status 1).
"""

from __future__ import annotations


class ModelError(RuntimeError):
    """A hardware model broke a rule of the kernel (wiring, protocol or termination)."""


class UnconnectedPortError(ModelError):
    """A message was sent to, or awaited on, a port that no link is connected to."""


class WiringError(ModelError):
    """A port, link or block was connected or constructed against the rules."""


class MessageTypeError(ModelError):
    """A port received a message of a type it does not declare."""


class UnansweredRequestError(ModelError):
    """A request registered as outstanding had no response by the end of the simulation."""


class DoubleAnswerError(ModelError):
    """A response matched no outstanding request (answered twice, or never registered)."""


class CycleLimitError(ModelError):
    """The simulation was still busy when it reached its max-cycle guard."""


class DeadlockError(ModelError):
    """The event queue ran dry before the awaited completion event fired."""
