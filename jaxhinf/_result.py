"""One convention for what estimators return: frozen dataclasses registered as pytrees.

Array fields are leaves, so a result goes through ``jit``, ``vmap``, ``tree_map`` and the Monte
Carlo harness as it is; fields named ``static`` (a method's name, a status word, a count fixed
by the configuration) are metadata of the tree, never leaves, so no ``tree_map`` over a result
needs a special case for a string.

A result prints short: ``repr`` is one line of its leading fields (the class attribute
``_summary``, or the usual names such as ``gamma`` and ``status``), ``str`` a small table of
every field. Arrays are never printed in full: a scalar shows its value, an array its shape,
dtype and a summary (mean and range, counts of statuses); a field named ``status`` shows
status words (:mod:`jaxhinf._status`), whether it holds integer codes, strings or a
:class:`~jaxhinf.Status`. Traced values (inside ``jit`` or ``vmap``) show shape and dtype.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import jax
import numpy as np

from ._status import format_counts, status_counts, status_word

#: Fields that lead a result's ``repr`` when its class names no ``_summary``, in this order.
LEAD = ("gamma", "value", "status", "n_iterations", "n_experiments", "n_samples", "method")

_SMALL = 4  # arrays of up to this many elements print their values
_LONG = 60  # longer strings and reprs of other objects are cut
_WORDS = 4  # distinct statuses named in a field's counts (the table has 18)

_R = TypeVar("_R")


def _number(v: Any, digits: int = 4) -> str:
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, complex | np.complexfloating):
        return f"{complex(v):.{digits}g}"
    return f"{float(v):.{digits}g}"


def _cut(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= _LONG else text[: _LONG - 3] + "..."


def _array(x: Any, status: bool, short: bool) -> str:
    """Shape, dtype and a summary of an array (a concrete one; the caller handles tracers).

    ``short`` (a ``repr`` line): the shape without the dtype, and the range without the mean.
    """
    arr = np.asarray(x)
    if arr.ndim == 0:
        item = arr.item()
        if status:
            return status_word(item)
        return repr(_cut(item)) if isinstance(item, str) else _number(item)
    if status and arr.size:
        counts = status_counts(arr)
        shown = dict(list(counts.items())[:_WORDS])
        more = f", +{len(counts) - _WORDS} more" if len(counts) > _WORDS else ""
        return "{" + format_counts(shown) + more + "}"
    head = f"{arr.shape}" if short and arr.size else f"{arr.shape} {arr.dtype}"
    kind = arr.dtype.kind
    if arr.size == 0 or kind not in "biufcUS":
        return head
    if arr.size <= _SMALL and kind != "U" and kind != "S":
        return f"{head} [{', '.join(_number(v) for v in arr.ravel())}]"
    if kind in "biuf" and np.all(arr == arr.flat[0]):
        return f"{head} all {_number(arr.flat[0])}"
    if kind == "b":
        return f"{head} {int(arr.sum())} true"
    if kind in "iu":
        return (
            f"{head} {arr.min()}..{arr.max()}"
            if short
            else (f"{head} [min {arr.min()}, max {arr.max()}]")
        )
    if kind in "US":
        values = np.unique(arr)
        if values.size > _SMALL:
            return f"{head} {values.size} distinct"
        return "{" + ", ".join(f"{_cut(str(v))}: {int(np.sum(arr == v))}" for v in values) + "}"
    if kind == "c":
        arr = np.abs(arr)
        head += " |.|"
    finite = arr[np.isfinite(arr)]
    if finite.size == 0:
        return f"{head} no finite value"
    if short:
        text = f"{head} {_number(finite.min(), 3)}..{_number(finite.max(), 3)}"
    else:
        text = f"{head} mean {_number(finite.mean())} [min {_number(finite.min())}, "
        text += f"max {_number(finite.max())}]"
    if finite.size < arr.size:
        text += f" {arr.size - finite.size} non-finite"
    return text


def describe(value: Any, *, status: bool = False, short: bool = False) -> str:
    """A short text of one field's value: never an array in full, never an exception.

    Parameters
    ----------
    value : a scalar, an array (numpy or JAX, concrete or traced), a string, ``None``, a
        nested result or any other object.
    status : the value is a status (integer codes, strings or a :class:`~jaxhinf.Status`):
        print its words.
    short : for a ``repr`` line: an array's shape without its dtype and its range (3 digits)
        without its mean, a nested result by its first two summary fields.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf._result import describe
    >>> describe(np.float64(1.33704)), describe(np.array([2, 2, 1]), status=True)
    ('1.337', '{converged: 1, max_iter: 2}')
    >>> describe(np.linspace(0.0, 1.0, 1000)), describe(np.linspace(0.0, 1.0, 1000), short=True)
    ('(1000,) float64 mean 0.5 [min 0, max 1]', '(1000,) 0..1')
    >>> describe(("the record is not periodic: the period mean of the output y drifts", "x"))
    "(2) 'the record is not periodic: the period mean of the output...'"
    """
    try:
        if value is None:
            return "None"
        if status and isinstance(value, str | int | np.integer):
            return status_word(value)
        if isinstance(value, str):
            return repr(_cut(value))
        if isinstance(value, bool | int | float | complex | np.number | np.bool_):
            return _number(value)
        if isinstance(value, jax.core.Tracer):
            return f"{tuple(value.shape)} {value.dtype} traced"
        if isinstance(value, np.ndarray | jax.Array):
            return _array(value, status, short)
        if getattr(type(value), "__jaxhinf_result__", False):
            if short:  # a nested result: its leading fields only, so the line stays short
                return summary_line(value, _summary_names(type(value))[:2], more=True)
            return repr(value)
        if isinstance(value, dict):
            return _cut("{" + ", ".join(map(str, value)) + "}")
        if isinstance(value, tuple | list) and value and all(isinstance(v, str) for v in value):
            # sentences (warnings, notes): how many, and the start of the first
            return f"({len(value)}) {_cut(value[0])!r}"
        if hasattr(value, "shape") and hasattr(value, "dtype"):  # e.g. jax.ShapeDtypeStruct
            return f"{tuple(value.shape)} {value.dtype}"
        text = repr(value)
        if "\n" in text or len(text) > _LONG:
            return f"{type(value).__name__}(...)"
        return text
    except Exception:  # a repr must not fail (a deleted buffer, a sharded array, ...)
        shape, dtype = getattr(value, "shape", None), getattr(value, "dtype", None)
        if shape is not None and dtype is not None:
            return f"{tuple(shape)} {dtype}"
        return f"{type(value).__name__}(...)"


def _summary_names(cls: type) -> tuple[str, ...]:
    names = [f.name for f in dataclasses.fields(cls)]
    chosen = getattr(cls, "_summary", None)
    if chosen is None:
        chosen = tuple(n for n in LEAD if n in names) or tuple(names[:4])
    return tuple(chosen)


def summary_line(obj: Any, names: Sequence[str] | None = None, *, more: bool = False) -> str:
    """``Name(field=value, ...)`` of the fields ``names`` (default: the class's summary).

    ``more``: end with ``...`` (the line leaves fields out).
    """
    names = _summary_names(type(obj)) if names is None else names
    parts = [f"{n}={describe(getattr(obj, n), status=n == 'status', short=True)}" for n in names]
    return f"{type(obj).__name__}({', '.join(parts + (['...'] if more else []))})"


def summary_table(obj: Any) -> str:
    """The class name, then one line per field: ``name  value``."""
    names = [f.name for f in dataclasses.fields(obj)]
    width = max(map(len, names), default=0)
    rows = [f"  {n:<{width}}  {describe(getattr(obj, n), status=n == 'status')}" for n in names]
    return "\n".join([type(obj).__name__, *rows])


def _replace(self: _R, **changes: Any) -> _R:
    # every result's ``replace`` (no docstring: the API pages list no member for it)
    return dataclasses.replace(self, **changes)


def result(
    cls: type | None = None, *, static: tuple[str, ...] = ()
) -> type | Callable[[type], type]:
    """Make ``cls`` a frozen dataclass and register it as a pytree with ``static`` metadata.

    The class gains ``replace(**changes)`` (a copy with some fields changed), a one-line
    ``repr`` of the fields named by its ``_summary`` class attribute (a tuple of field names;
    default: those of :data:`LEAD` it has, else its first four) and a ``str`` table of every
    field, unless it defines its own.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> @result(static=("method",))
    ... class R:
    ...     gamma: jax.Array
    ...     method: str
    >>> r = jax.tree_util.tree_map(lambda x: 2 * x, R(jnp.ones(2), "paper"))
    >>> r.gamma.tolist(), r.method, r.replace(method="lanczos").method
    ([2.0, 2.0], 'paper', 'lanczos')
    >>> R(jnp.linspace(1.0, 2.0, 1000), "paper")
    R(gamma=(1000,) 1..2, method='paper')
    >>> print(R(jnp.linspace(1.0, 2.0, 1000), "paper"))
    R
      gamma   (1000,) float64 mean 1.5 [min 1, max 2]
      method  'paper'

    """

    def wrap(cls: type) -> type:
        own = {name for name in ("__repr__", "__str__") if name in cls.__dict__}
        cls = dataclasses.dataclass(frozen=True, repr=False)(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = set(static) - set(names)
        if unknown:
            raise TypeError(f"{cls.__name__}: static names no field: {sorted(unknown)}")
        unknown = set(getattr(cls, "_summary", None) or ()) - set(names)
        if unknown:
            raise TypeError(f"{cls.__name__}: _summary names no field: {sorted(unknown)}")
        jax.tree_util.register_dataclass(
            cls, data_fields=[n for n in names if n not in static], meta_fields=list(static)
        )
        cls.replace = _replace
        cls.__jaxhinf_result__ = True
        if "__repr__" not in own:
            cls.__repr__ = summary_line
        if "__str__" not in own:
            cls.__str__ = summary_table
        return cls

    return wrap if cls is None else wrap(cls)
