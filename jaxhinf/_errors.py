"""Exceptions raised at the Python boundary of jaxhinf.

Two families, so that a caller (and the command line) can tell a mistake in what was given from
a failure of the computation:

- :class:`InputError`: an argument or a file is not what was expected (a shape, a value, a
  type, a sample time, an unstable system where a stable one is required). The message names
  the argument or the file. The command line reports these as one line with exit status 2.
- :class:`NumericalError`: the input was acceptable but a computation failed (a solver, a
  factorization, an iteration that produced non-finite numbers). The command line reports
  these, and any exception that is not a :class:`JaxhinfError`, as an internal failure with
  exit status 1, naming the stage.

Every class also derives from the builtin a user would expect (``ValueError``, ``TypeError``,
``RuntimeError``), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

import contextlib


class JaxhinfError(Exception):
    """Base class of every error raised by jaxhinf."""


class InputError(JaxhinfError, ValueError):
    """An argument or a file is not what was expected; the message names it."""


class InputTypeError(InputError, TypeError):
    """An argument has the wrong type."""


class ShapeError(InputError):
    """An array has the wrong rank or inconsistent dimensions."""


class NonFiniteError(InputError):
    """An array that must be finite contains NaN or Inf."""


class SampleTimeError(InputError):
    """Systems with different or incompatible sample times were combined."""


class UnstableSystemError(InputError):
    """A stable system was required."""


class IllPosedError(InputError):
    """An interconnection is not well posed (its algebraic loop is singular)."""


class OrderError(InputError, RuntimeError):
    """A call out of order: the object's state does not allow it (``tell`` before ``ask``)."""


class NumericalError(JaxhinfError, RuntimeError):
    """A computation on acceptable input failed (not the caller's mistake)."""


class SolverError(NumericalError):
    """An external solver (SLICOT, an SDP solver) failed."""


@contextlib.contextmanager
def stage(name: str):
    """Label any exception raised inside with ``name`` (a note ``"stage: name"``).

    The command line reports the innermost stage of an internal failure.

    Examples
    --------
    >>> try:
    ...     with stage("nominal model"):
    ...         raise RuntimeError("boom")
    ... except RuntimeError as err:
    ...     print(stage_of(err))
    nominal model
    """
    try:
        yield
    except BaseException as err:
        if stage_of(err) is None:  # keep the innermost stage
            err.add_note(f"stage: {name}")
        raise


def stage_of(err: BaseException) -> str | None:
    """The stage that :func:`stage` attached to ``err``, or ``None``."""
    for note in getattr(err, "__notes__", ()):
        if note.startswith("stage: "):
            return note[len("stage: ") :]
    return None
