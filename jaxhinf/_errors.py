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
    """Base class of every error raised by jaxhinf.

    Catch it to handle anything jaxhinf raises on purpose (a bad argument or a failed
    computation), and nothing else.

    See Also
    --------
    InputError : the argument or file was not what was expected.
    NumericalError : a computation on acceptable input failed.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> try:
    ...     jh.as_statespace(3.0)
    ... except jh.JaxhinfError as err:
    ...     print(type(err).__name__, isinstance(err, jh.InputError))
    InputTypeError True
    """


class InputError(JaxhinfError, ValueError):
    """An argument or a file is not what was expected; the message names it.

    A ``ValueError`` too. The command line prints it as one line and exits with status 2.

    See Also
    --------
    JaxhinfError : the base class of both families.
    NumericalError : the other family: a computation failed.
    InputTypeError, ShapeError : the commonest kinds of bad argument.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> exp = jh.Experiment.from_system(jh.plants.two_mass(), 64)
    >>> try:
    ...     jh.power_iteration(exp, np.ones((2, 64)), method="nope")
    ... except jh.InputError as err:
    ...     print(err)
    method must be one of ['lanczos', 'paper'], got 'nope'
    """


class RecordError(InputError):
    """A data or record file cannot be read, or is not what was asked of it.

    Raised by the reader of untrusted records (``jaxhinf estimate --data``, a campaign's
    records). The message names the file and the position (a line and column, a variable, a
    byte offset) and quotes the file only through :func:`token`.

    Examples
    --------
    >>> import os, tempfile
    >>> import jaxhinf as jh
    >>> from jaxhinf._records import Limits, read_record
    >>> path = os.path.join(tempfile.mkdtemp(), "r.csv")
    >>> with open(path, "w") as f:
    ...     _ = f.write("u,y\\n1,2\\n3,oops\\n")
    >>> try:
    ...     read_record(path, Limits(max_bytes=1000))
    ... except jh.InputError as err:
    ...     print(type(err).__name__, str(err).replace(path, "r.csv"))
    RecordError r.csv: line 3, column 2: cannot read it as a .csv file (the samples are not numbers: could not convert string 'oops')
    """


class CampaignLocked(InputError):
    """Another process is changing the campaign directory (the lock is held).

    Examples
    --------
    >>> from jaxhinf._errors import CampaignLocked, InputError
    >>> issubclass(CampaignLocked, InputError)
    True
    """


class UsageError(InputError):
    """A command-line request that cannot be carried out as given (exit status 2).

    Examples
    --------
    >>> from jaxhinf._errors import UsageError
    >>> str(UsageError("jaxhinf bench needs a source checkout"))
    'jaxhinf bench needs a source checkout'
    """


class InputTypeError(InputError, TypeError):
    """An argument has the wrong type.

    See Also
    --------
    InputError : its base class (also a ``ValueError``).
    ShapeError : an array of the wrong shape.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> try:
    ...     jh.StateSpace("a", [[1.0]], [[1.0]], [[0.0]])
    ... except jh.InputTypeError as err:
    ...     print(err, "|", isinstance(err, TypeError))
    A must hold numbers, got an array of dtype <U1 | True
    """


class ShapeError(InputError):
    """An array has the wrong rank or inconsistent dimensions.

    See Also
    --------
    InputError : its base class.
    InputTypeError : an argument of the wrong type.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> try:
    ...     jh.StateSpace([[1.0, 2.0]], [[1.0]], [[1.0]], [[0.0]])
    ... except jh.ShapeError as err:
    ...     print(err)
    A must have shape (..., 2, 2) for a system with 2 states, 1 inputs and 1 outputs, got (1, 2)
    """


class NonFiniteError(InputError):
    """An array that must be finite contains NaN or Inf.

    See Also
    --------
    InputError : its base class.
    power_iteration : raises it for a NaN/Inf experiment unless ``throw=False``.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> try:
    ...     jh.StateSpace([[np.nan]], [[1.0]], [[1.0]], [[0.0]])
    ... except jh.NonFiniteError as err:
    ...     print(err)
    A must be finite; it contains NaN or Inf
    """


class SampleTimeError(InputError):
    """Systems with different or incompatible sample times were combined.

    See Also
    --------
    InputError : its base class.
    c2d : from continuous to discrete time.
    as_statespace : set the sample time of a system.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g1 = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=1.0)
    >>> g2 = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.5)
    >>> try:
    ...     jh.series(g1, g2)
    ... except jh.SampleTimeError as err:
    ...     print(err)
    systems have different sample times [0.5, 1.0]
    """


class UnstableSystemError(InputError):
    """A stable system was required.

    See Also
    --------
    InputError : its base class.
    is_stable : check stability first.
    Experiment : ``from_system(..., allow_unstable=True)`` accepts one.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> unstable = jh.StateSpace([[1.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> try:
    ...     jh.Experiment.from_system(unstable, 16)
    ... except jh.UnstableSystemError as err:
    ...     print(str(err)[:46])
    sys is not stable (largest pole radius 1.5): i
    """


class IllPosedError(InputError):
    """An interconnection is not well posed (its algebraic loop is singular).

    See Also
    --------
    InputError : its base class.
    feedback, lft : the interconnections that close algebraic loops.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> def gain(k):  # a static system
    ...     return jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]])
    >>> try:
    ...     jh.feedback(gain(1.0), gain(-1.0))  # I + G K = 0
    ... except jh.IllPosedError as err:
    ...     print(err)
    feedback is not well posed: I - D_loop is singular (condition number inf)
    """


class OrderError(InputError, RuntimeError):
    """A call out of order: the object's state does not allow it (``tell`` before ``ask``).

    See Also
    --------
    InputError : its base class (also a ``RuntimeError``).
    PowerIteration : the ask/tell protocol (``ask`` before every ``tell``).

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> est = jh.PowerIteration(n_inputs=1, n_outputs=1, N=16, key=jax.random.key(0))
    >>> try:
    ...     est.tell(np.ones((1, 16)))
    ... except jh.OrderError as err:
    ...     print(err)
    tell() before ask(): ask for the experiment's input first
    """


class NumericalError(JaxhinfError, RuntimeError):
    """A computation on acceptable input failed (not the caller's mistake).

    A ``RuntimeError`` too. The command line reports it as an internal failure (exit status 1)
    naming the stage.

    See Also
    --------
    JaxhinfError : the base class of both families.
    SolverError : an external solver failed.
    InputError : the other family: the input was not acceptable.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> try:
    ...     jh.hinf_norm(g, timeout=1e-6)  # SLICOT killed after a microsecond
    ... except jh.NumericalError as err:
    ...     print(type(err).__name__, isinstance(err, RuntimeError))
    SolverError True
    """


class SolverError(NumericalError):
    """An external solver (SLICOT, an SDP solver) failed.

    See Also
    --------
    NumericalError : its base class.
    hinf_norm : raises it when AB13DD fails or exceeds ``timeout``.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> try:
    ...     jh.hinf_norm(g, timeout=1e-6)
    ... except jh.SolverError as err:
    ...     print(str(err)[:52])
    SLICOT AB13DD did not finish within timeout=1e-06 s
    """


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


def token(value, limit: int = 40) -> str:
    """``repr(value)``, cut to about ``limit`` characters: how a message quotes what it was given.

    A message names the file and the position (line, column, key) and quotes a value only
    through this: escaped (``repr`` shows control characters, terminal escapes and invisible
    formatting characters as ``\\x1b``, ``\\u202e``), and short, so that neither a 5000-character
    id nor a line of an unexpected file is copied into a terminal or a log. A cut value says
    how long it was.

    Examples
    --------
    >>> token("c1")
    "'c1'"
    >>> token("\\x1b[2J")
    "'\\\\x1b[2J'"
    >>> token("x" * 5000)
    "'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx... (5000 characters)"
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f" ({len(value)} characters)" if isinstance(value, (str, bytes)) else ""
    return text[:limit] + "..." + size
