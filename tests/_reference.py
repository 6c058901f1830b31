"""Independent float64 references and random test systems shared by the tests.

Nothing here uses jaxhinf: the references are numpy / scipy / slycot only (plus a counter of
JAX compilations, for the no-recompilation tests).
"""

from __future__ import annotations

import math

import jax
import numpy as np

#: Wall-clock limit of every test that runs a subprocess (an example, the README's blocks, a
#: multi-process run): the slowest, examples/idda_trms.py --quick, takes about 80 s on a quiet
#: 2-core machine, so 1200 s passes with 4x the load and more. A limit only catches a hang;
#: no test fails for being slow.
SUBPROCESS_TIMEOUT = 1200


def random_stable_system(
    rng: np.random.Generator,
    n: int,
    p: int,
    q: int,
    radius: tuple[float, float] = (0.2, 0.95),
    lightly_damped: int = 0,
    zeta: float = 1e-3,
    near_unit: int = 0,
):
    """A random stable discrete-time (A, B, C, D) built from chosen poles.

    ``lightly_damped`` complex pole pairs get damping ratio ``zeta`` at a random natural
    frequency; ``near_unit`` real poles sit at ``|z| = 0.999``. A random orthogonal similarity
    makes ``A`` dense without hurting its conditioning.
    """
    poles = []
    for _ in range(lightly_damped):
        if len(poles) + 2 > n:
            break
        wn = rng.uniform(0.05, 2.5)
        poles.append(np.exp(-zeta * wn + 1j * wn * np.sqrt(1 - zeta**2)))
    for _ in range(near_unit):
        if len(poles) + (2 if poles and np.iscomplexobj(poles) else 1) > n:
            break
        poles.append(0.999 * rng.choice([-1.0, 1.0]))
    blocks = []
    for z in poles:
        if abs(np.imag(z)) > 0:
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
        else:
            blocks.append(np.array([[np.real(z)]]))
    size = sum(b.shape[0] for b in blocks)
    while size < n:
        r = rng.uniform(*radius)
        if n - size >= 2 and rng.random() < 0.6:
            th = rng.uniform(0.05, np.pi - 0.05)
            blocks.append(r * np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]]))
            size += 2
        else:
            blocks.append(np.array([[r * rng.choice([-1.0, 1.0])]]))
            size += 1
    A = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = b.shape[0]
        A[i : i + k, i : i + k] = b
        i += k
    Q, _ = np.linalg.qr(rng.standard_normal((n, n))) if n else (np.zeros((0, 0)), None)
    A = Q @ A @ Q.T
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, q))
    return A, B, C, D


def simulate_numpy(A, B, C, D, u, x0=None):
    """Plain float64 state recursion: u (q, N) -> y (p, N)."""
    n = A.shape[0]
    x = np.zeros(n) if x0 is None else np.asarray(x0, float)
    y = np.empty((C.shape[0], u.shape[1]))
    for k in range(u.shape[1]):
        y[:, k] = C @ x + D @ u[:, k]
        x = A @ x + B @ u[:, k]
    return y


def markov_numpy(A, B, C, D, N):
    h = np.empty((N, C.shape[0], B.shape[1]))
    h[0] = D
    X = B.copy()
    for k in range(1, N):
        h[k] = C @ X
        X = A @ X
    return h


def lifted_dense_numpy(h, N):
    """Channel-major block lower-triangular Toeplitz matrix, built entry by entry."""
    p, q = h.shape[1:]
    T = np.zeros((p * N, q * N))
    for i in range(p):
        for j in range(q):
            for t in range(N):
                for s in range(t + 1):
                    if t - s < h.shape[0]:
                        T[i * N + t, j * N + s] = h[t - s, i, j]
    return T


def slicot_hinf(A, B, C, D, discrete=True):
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    g, f = slycot.ab13dd(
        "D" if discrete else "C", "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, 1e-13
    )
    return g, f


def rel_err(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def lifted_dense_scipy(h, N):
    """Channel-major block lower-triangular Toeplitz matrix from ``scipy.linalg.toeplitz``.

    The same matrix as :func:`lifted_dense_numpy` (block ``(i, j)`` is the Toeplitz matrix of
    ``h[:, i, j]``, zero beyond ``h.shape[0]``), fast enough for ``N`` in the hundreds and
    complex ``h``. Unbatched: ``h`` is ``(Nh, p, q)``.
    """
    import scipy.linalg

    h = np.asarray(h)
    Nh, p, q = h.shape
    col = np.zeros((N, p, q), dtype=h.dtype)
    col[: min(N, Nh)] = h[:N]
    T = np.zeros((p * N, q * N), dtype=h.dtype)
    zero_row = np.zeros(N, dtype=h.dtype)
    for i in range(p):
        for j in range(q):
            T[i * N : (i + 1) * N, j * N : (j + 1) * N] = scipy.linalg.toeplitz(
                col[:, i, j], zero_row
            )
    return T


def dlsim_reference(A, B, C, D, u, x0=None):
    """``scipy.signal.dlsim`` for u (q, N) -> y (p, N), or record by record for u (k, q, N);
    the static-gain case n = 0 is ``D u``."""
    import scipy.signal

    A, B, C, D, u = (np.asarray(X, float) for X in (A, B, C, D, u))
    if u.ndim == 3:
        return np.stack([dlsim_reference(A, B, C, D, ui, x0) for ui in u])
    if A.shape[0] == 0:
        return D @ u
    _, y, _ = scipy.signal.dlsim((A, B, C, D, 1.0), u.T, x0=x0)
    return np.asarray(y).reshape(u.shape[1], C.shape[0]).T


def c2d_zoh_scipy(A, B, C, D, dt):
    """Zero-order hold by ``scipy.signal.cont2discrete``: returns ``(Ad, Bd, Cd, Dd)``."""
    import scipy.signal

    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method="zoh")
    return Ad, Bd, Cd, Dd


def random_stable_continuous(rng: np.random.Generator, n: int, p: int, q: int):
    """A random stable continuous-time (A, B, C, D): eigenvalues with real parts in [-3, -0.2]."""
    M = rng.standard_normal((n, n))
    A = M - (np.max(np.real(np.linalg.eigvals(M))) + rng.uniform(0.2, 1.0)) * np.eye(n) if n else M
    A = A / max(1.0, np.max(np.abs(np.linalg.eigvals(A))) / 3.0) if n else A
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, q))
    return A, B, C, D


class CompileCounter:
    """Counts XLA backend compilations in a ``with`` block (any jitted function, any depth)."""

    def __init__(self):
        self.count = 0

    def _listener(self, event, *args, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            self.count += 1

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)


def lrm_numpy(U, Y, frequency, n_window, orders, denominator="matrix", variable="bilinear"):
    """Per-bin local rational / polynomial fit with ``numpy.linalg.lstsq`` (independent reference).

    ``U (E, q, K)``, ``Y (E, p, K)``; builds every equation of (8)-(12) explicitly in a Python
    loop over bins, experiments, window lines and outputs. Returns the FRF at each bin (K, p, q)
    and the numerator coefficient matrices (K, n_num + 1, p, q) in the scaled variable.
    """
    U, Y, w = np.asarray(U), np.asarray(Y), np.asarray(frequency, float)
    E, q, K = U.shape
    p = Y.shape[1]
    nn, nd, nt = orders
    width = 2 * n_window + 1
    frf = np.zeros((K, p, q), complex)
    nums = np.zeros((K, nn + 1, p, q), complex)
    gaps = np.diff(w)
    for k in range(K):
        s = min(max(k - n_window, 0), K - width)
        lines = range(s, s + width)
        dl = gaps[k - 1] if k > 0 else gaps[0]
        dr = gaps[k] if k < K - 1 else gaps[-1]
        delta = 0.5 * (dl + dr)
        if variable == "bilinear":
            xi = np.array([np.tan((w[j] - w[k]) / 2) / np.tan(delta / 2) for j in lines])
        else:
            xi = np.array([(w[j] - w[k]) / delta for j in lines])
        x = xi / np.max(np.abs(xi))
        # unknowns per output row i: N[i, j, s], M[e, s], D[i, l, s>=1] (matrix) or d[s] shared
        rows, rhs = [], []
        n_base = q * (nn + 1) + E * (nt + 1)
        n_row = n_base + (p * nd if denominator == "matrix" else 0)
        n_tot = p * n_row + (nd if denominator == "scalar" else 0)
        for i in range(p):
            for e in range(E):
                for a, j in enumerate(lines):
                    row = np.zeros(n_tot, complex)
                    off = i * n_row
                    for jj in range(q):
                        for o in range(nn + 1):
                            row[off + jj * (nn + 1) + o] = U[e, jj, j] * x[a] ** o
                    for o in range(nt + 1):
                        row[off + q * (nn + 1) + e * (nt + 1) + o] = x[a] ** o
                    for o in range(1, nd + 1):
                        if denominator == "matrix":
                            for ll in range(p):
                                row[off + n_base + ll * nd + (o - 1)] = -Y[e, ll, j] * x[a] ** o
                        else:
                            row[p * n_row + (o - 1)] = -Y[e, i, j] * x[a] ** o
                    rows.append(row)
                    rhs.append(Y[e, i, j])
        theta = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
        for i in range(p):
            for jj in range(q):
                for o in range(nn + 1):
                    nums[k, o, i, jj] = theta[i * n_row + jj * (nn + 1) + o]
        frf[k] = nums[k, 0]
    return frf, nums


def result_fields(cls) -> list[str]:
    """The field names of a result class: a frozen dataclass, or a NamedTuple (parameters)."""
    import dataclasses

    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return list(cls._fields)


def assert_documented(obj) -> None:
    """A public name's docstring: a result class names every field; anything else has an
    Examples section and names every argument."""
    import dataclasses
    import enum
    import inspect

    doc = inspect.getdoc(obj) or ""
    if isinstance(obj, enum.EnumMeta):  # an enumeration: its members are its documentation
        assert "Examples" in doc and all(m.name in doc or str(m.value) in doc for m in obj), obj
        return
    if inspect.isclass(obj) and (dataclasses.is_dataclass(obj) or issubclass(obj, tuple)):
        for field in result_fields(obj):
            assert field in doc, f"{obj.__name__}: attribute {field!r} is not documented"
        return
    assert "Examples" in doc, f"{obj.__name__} has no Examples section"
    target = obj.__init__ if inspect.isclass(obj) else obj
    for name in inspect.signature(target).parameters:
        if name not in ("self", "argv"):
            assert name in doc, f"{obj.__name__}: argument {name!r} is not documented"


def non_normal_system(rng: np.random.Generator, n: int = 13, p: int = 2, q: int = 2,
                      cond: float = 4e3, radius: float = 0.999):  # fmt: skip
    """A stable system whose eigenvector matrix has condition ~``cond``: modal rotation blocks of
    radius up to ``radius`` behind a random similarity with singular values ``1 .. cond``
    (transient growth, the case where reused matrix powers lose digits)."""
    radii = radius * np.array([1.0, 0.996, 0.991, 0.981, 0.951, 0.901])
    Am = np.zeros((n, n))
    for i, r in enumerate(radii[: n // 2]):
        th = rng.uniform(0.05, 2.5)
        Am[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = r * np.array(
            [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
        )
    for i in range(2 * len(radii[: n // 2]), n):
        Am[i, i] = 0.97
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = U @ np.diag(np.geomspace(1.0, cond, n)) @ V.T
    A = T @ Am @ np.linalg.inv(T)
    return A, rng.standard_normal((n, q)), rng.standard_normal((p, n)), rng.standard_normal((p, q))


def as_decimal(M) -> np.ndarray:
    """``M`` as an object array of exact :class:`decimal.Decimal` values (every float is one)."""
    import decimal

    M = np.asarray(M, dtype=float)
    return np.array([decimal.Decimal(v) for v in M.ravel()], dtype=object).reshape(M.shape)


def simulate_decimal(A, B, C, D, u, x0=None, digits: int = 50) -> np.ndarray:
    """The state recursion in ``digits``-digit decimal arithmetic (Python's ``decimal``: the
    same on every platform, unlike numpy's longdouble), rounded to float64: ``(p, N)``."""
    import decimal

    with decimal.localcontext() as ctx:
        ctx.prec = digits
        Ad, Bd, Cd, Dd, ud = (as_decimal(M) for M in (A, B, C, D, u))
        x = as_decimal(np.zeros(Ad.shape[0]) if x0 is None else x0)
        y = np.empty((Cd.shape[0], ud.shape[-1]), dtype=object)
        for k in range(ud.shape[-1]):
            y[:, k] = Cd @ x + Dd @ ud[:, k]
            x = Ad @ x + Bd @ ud[:, k]
        return y.astype(float)


# -- the benchmarks' systems and references (bench/ imports them from here: one copy) ---------


def random_modal_system(rng: np.random.Generator, n: int, p: int, q: int, rmax: float = 0.97):
    """Random stable discrete-time (A, B, C, D): real modal blocks with poles in
    ``0.3 <= |z| <= rmax``, mixed by a well-conditioned random similarity (cond <= 4), and
    ``C`` scaled by ``1/sqrt(n)``. The systems of bench/simulation.py, bench/power_iteration.py
    and bench/local_models.py (their recorded results were drawn by it)."""
    A = np.zeros((n, n))
    k = 0
    while k < n:
        if n - k >= 2 and rng.random() < 0.75:
            r, th = rng.uniform(0.3, rmax), rng.uniform(0.02, np.pi - 0.02)
            A[k : k + 2, k : k + 2] = r * np.array(
                [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
            )
            k += 2
        else:
            A[k, k] = rng.uniform(-rmax, rmax)
            k += 1
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    S = Q * rng.uniform(0.5, 2.0, n)
    A = S @ A @ np.linalg.inv(S)
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n)) / math.sqrt(n)
    D = rng.standard_normal((p, q))
    return A, B, C, D


def resonant_siso_system(omegas, zeta: float, rng: np.random.Generator):
    """SISO system with resonances at ``omegas`` (rad/sample), damping ``zeta``, zero D;
    poles at ``exp(-zeta w) e^{+-j w sqrt(1 - zeta^2)}``, mixed by a random orthogonal matrix."""
    n = 2 * len(omegas)
    A = np.zeros((n, n))
    for i, w in enumerate(omegas):
        r, th = math.exp(-zeta * w), w * math.sqrt(1 - zeta**2)
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = r * np.array(
            [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
        )
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (
        Q @ A @ Q.T,
        Q @ rng.standard_normal((n, 1)),
        rng.standard_normal((1, n)) @ Q.T,
        np.zeros((1, 1)),
    )


def random_descriptor_model(rng: np.random.Generator, n: int, p: int = 2, q: int = 2,
                            where: str = "inside"):  # fmt: skip
    """A lightly damped local model ``C (xi E - A)^{-1} B + D`` in a random descriptor basis,
    and its modal data ``(lam, b, c, D)`` (``G(xi) = c (xi - Lambda)^{-1} b + D``).

    ``where``: ``"end"`` puts the dominant resonance just outside the right end of
    ``[-1, 1]`` (the peak at ``xi = 1``), ``"left"`` near the left end, ``"inside"`` anywhere.
    """
    lam = rng.uniform(-1.4, 1.4, n) + 1j * rng.choice([-1, 1], n) * 10 ** rng.uniform(-3, -0.7, n)
    if where == "end":
        lam[0] = 1.02 + 2e-3j
    elif where == "left":
        lam[0] = -1.0 + 3e-3j
    b = rng.normal(size=(n, q)) + 1j * rng.normal(size=(n, q))
    c = rng.normal(size=(p, n)) + 1j * rng.normal(size=(p, n))
    D = 0.05 * (rng.normal(size=(p, q)) + 1j * rng.normal(size=(p, q)))
    T = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
    S = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
    # c (xi - Lambda)^{-1} b = (c T) (xi S T - S Lambda T)^{-1} (S b)
    return (S @ T, S @ np.diag(lam) @ T, S @ b, c @ T, D), (lam, b, c, D)


def longdouble_reference(A, B, C, D, u) -> np.ndarray:
    """State recursion in numpy ``longdouble`` (80-bit on x86, float64 elsewhere: say which
    when quoting it), ``u (k, q, N) -> y (k, p, N)``."""
    A, B, C, D = (np.asarray(X, np.longdouble) for X in (A, B, C, D))
    ul = np.asarray(u, np.longdouble)
    k, _, N = ul.shape
    x = np.zeros((k, A.shape[0]), np.longdouble)
    y = np.empty((k, C.shape[0], N), np.longdouble)
    for t in range(N):
        y[:, :, t] = x @ C.T + ul[:, :, t] @ D.T
        x = x @ A.T + ul[:, :, t] @ B.T
    return y
