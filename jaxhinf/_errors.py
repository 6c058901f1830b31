"""Exceptions raised at the Python boundary of jaxhinf.

Every class also derives from the builtin a user would expect (``ValueError``, ``TypeError``),
so ``except ValueError`` keeps working.
"""

from __future__ import annotations


class JaxhinfError(Exception):
    """Base class of every error raised by jaxhinf."""


class ShapeError(JaxhinfError, ValueError):
    """An array has the wrong rank or inconsistent dimensions."""


class NonFiniteError(JaxhinfError, ValueError):
    """An array that must be finite contains NaN or Inf."""


class SampleTimeError(JaxhinfError, ValueError):
    """Systems with different or incompatible sample times were combined."""


class UnstableSystemError(JaxhinfError, ValueError):
    """A stable system was required."""


class IllPosedError(JaxhinfError, ValueError):
    """An interconnection is not well posed (its algebraic loop is singular)."""


class SolverError(JaxhinfError, RuntimeError):
    """An external solver (SLICOT, an SDP solver) failed."""
