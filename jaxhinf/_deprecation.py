"""Deprecation aliases: old ways of calling that still work, with a warning saying what to write.

Nothing public is removed without one of these (issue "The second renovation", acceptance).
"""

from __future__ import annotations

import functools
import warnings


def keyword_only_after(n_positional: int, old_order: tuple[str, ...]):
    """Make the parameters after the first ``n_positional`` keyword-only, gently.

    The decorated function's signature has ``*`` after its essential arguments; a call that
    still passes the others by position (in ``old_order``, the order they had) works, with a
    :class:`FutureWarning` naming the keywords to write.

    Examples
    --------
    >>> import warnings
    >>> from jaxhinf._deprecation import keyword_only_after
    >>> @keyword_only_after(1, ("b", "c"))
    ... def f(a, *, c=3, b=2):
    ...     return a, b, c
    >>> f(1, c=4)
    (1, 2, 4)
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     f(1, 5)
    (1, 5, 3)
    >>> str(w[0].message)
    'f: pass b by keyword (b=...); passing it by position is deprecated and will stop working'
    """

    def wrap(fn):
        @functools.wraps(fn)
        def call(*args, **kwargs):
            if len(args) > n_positional:
                extra = args[n_positional:]
                if len(extra) > len(old_order):
                    raise TypeError(
                        f"{fn.__qualname__}() takes at most {n_positional + len(old_order)} "
                        f"positional arguments, got {len(args)}"
                    )
                names = old_order[: len(extra)]
                twice = sorted(set(names) & set(kwargs))
                if twice:
                    raise TypeError(f"{fn.__qualname__}() got multiple values for {twice}")
                warnings.warn(
                    f"{fn.__qualname__}: pass {', '.join(names)} by keyword "
                    f"({', '.join(f'{n}=...' for n in names)}); passing "
                    f"{'it' if len(names) == 1 else 'them'} by position is deprecated and will "
                    "stop working",
                    FutureWarning,
                    stacklevel=2,
                )
                kwargs.update(zip(names, extra, strict=True))
                args = args[:n_positional]
            return fn(*args, **kwargs)

        return call

    return wrap
