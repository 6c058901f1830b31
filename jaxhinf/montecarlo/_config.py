"""A Monte Carlo study described by a JSON or TOML file (``jaxhinf montecarlo CONFIG``).

Keys (unknown keys are an error, so a typo does not silently fall back to a default):

``study``         ``"power_iteration"`` or ``"lrm_peak"``
``system``        ``"two_mass"`` (:func:`jaxhinf.plants.two_mass`), a table ``{A, B, C, D, dt}``
                  or ``{file = "sys.npz"}`` (arrays ``A, B, C, D`` and scalar ``dt``)
``n``             realizations; ``seed`` (default 0) gives ``key = jax.random.key(seed)``
``N``             samples per experiment
``noise_std`` or ``snr``   the output noise (``snr`` for ``power_iteration`` only)
``n_iter``, ``method``, ``krylov_dim``   ``power_iteration`` settings
``n_window``, ``orders``   ``lrm_peak`` settings
``truth``         ``"hinf"`` (SLICOT, the default), a number, or ``"none"``
``batch_size``, ``chunk_size``, ``checkpoint``   harness settings (a relative checkpoint path is
                  relative to the file)
``distributed``   ``true``: join the SLURM / Open MPI job the process runs in (as
                  ``--distributed``; see :mod:`jaxhinf.montecarlo._distributed`)
``distributed_timeout``   seconds after which a silent process counts as lost (``--timeout``)
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._errors import InputError

if TYPE_CHECKING:  # imported where a study runs
    from ._result import MonteCarloResult
    from ._summaries import Summary

COMMON = {"study", "system", "n", "seed", "N", "noise_std", "truth", "batch_size", "chunk_size",
          "checkpoint", "distributed", "distributed_timeout"}  # fmt: skip
STUDY_KEYS = {
    "power_iteration": COMMON | {"snr", "n_iter", "method", "krylov_dim"},
    "lrm_peak": COMMON | {"n_window", "orders"},
}
MAIN_FIELD = {"power_iteration": "gamma", "lrm_peak": "gamma_inter"}


def load_config(path: str | os.PathLike) -> dict:
    """Read a ``.json`` or ``.toml`` study file into a dict (clear errors for bad files).

    The keys are those of :ref:`montecarlo-keys` (``study``, ``system``, ``n``, ``N``, the
    noise, the study's and the harness's settings); they are checked when the config is run.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its suffix (``.json`` or ``.toml``) picks the format.

    Returns
    -------
    config : dict
        The settings as read (TOML tables become nested dicts), not yet checked.

    See Also
    --------
    run_config : runs the study a config describes.
    power_iteration_study, lrm_peak_study : the two studies a config can name.

    Examples
    --------
    >>> import pathlib, tempfile, jaxhinf as jh
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "study.toml"
    >>> _ = f.write_text('study = "power_iteration"\\nsystem = "two_mass"\\nn = 100\\nN = 256')
    >>> jh.montecarlo.load_config(f)["n"]
    100
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {str(path)!r} does not exist")
    text = path.read_text()
    try:
        if path.suffix == ".json":
            config = json.loads(text)
        elif path.suffix == ".toml":
            config = tomllib.loads(text)
        else:
            raise InputError(f"config must be a .json or .toml file, got {path.name!r}")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise InputError(
            f"config {str(path)!r} is not valid {path.suffix[1:].upper()}: {err}"
        ) from err
    if not isinstance(config, dict):
        raise InputError(
            f"config {str(path)!r} must hold a table of settings, got {type(config).__name__}"
        )
    return config


def _system(spec, base: Path):
    from .._system._statespace import StateSpace
    from ..plants import two_mass

    if spec == "two_mass":
        return two_mass()
    if isinstance(spec, dict) and set(spec) == {"file"}:
        f = Path(spec["file"])
        f = f if f.is_absolute() else base / f
        if not f.is_file():
            raise FileNotFoundError(f"system file {str(f)!r} does not exist")
        with np.load(f) as z:
            missing = {"A", "B", "C", "D", "dt"} - set(z.files)
            if missing:
                raise InputError(f"system file {str(f)!r} lacks {sorted(missing)} (has {z.files})")
            return StateSpace(z["A"], z["B"], z["C"], z["D"], dt=float(z["dt"]))
    if isinstance(spec, dict) and set(spec) == {"A", "B", "C", "D", "dt"}:
        return StateSpace(spec["A"], spec["B"], spec["C"], spec["D"], dt=spec["dt"])
    raise InputError(
        f'system must be "two_mass", {{A, B, C, D, dt}} or {{file = "sys.npz"}}, got {spec!r}'
    )


def distributed_options(config: dict) -> dict:
    """``{"distributed": bool, "timeout": seconds or None}`` of a config's settings.

    Examples
    --------
    >>> from jaxhinf.montecarlo._config import distributed_options
    >>> distributed_options({"distributed": True, "distributed_timeout": 30})
    {'distributed': True, 'timeout': 30}
    """
    flag = config.get("distributed", False)
    if not isinstance(flag, bool):
        raise InputError(f"distributed must be true or false, got {flag!r}")
    timeout = config.get("distributed_timeout")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout >= 1
    ):
        raise InputError(f"distributed_timeout must be a number of seconds >= 1, got {timeout!r}")
    return {"distributed": flag, "timeout": timeout}


def study_from_config(config: dict, base_dir=".") -> tuple:
    """``(study, n, key, truth, main field, harness options)`` of a config dict."""
    import jax

    from .._hinf import hinf_norm
    from ._studies import lrm_peak_study, power_iteration_study

    kind = config.get("study")
    if kind not in STUDY_KEYS:
        raise InputError(f"study must be one of {sorted(STUDY_KEYS)}, got {kind!r}")
    unknown = set(config) - STUDY_KEYS[kind]
    if unknown:
        raise InputError(
            f"unknown setting(s) {sorted(unknown)} for study {kind!r}; allowed: "
            f"{sorted(STUDY_KEYS[kind])}"
        )
    for name in ("system", "n", "N"):
        if name not in config:
            raise InputError(f"config lacks {name!r}")
    base = Path(base_dir)
    sys = _system(config["system"], base)
    N, n = config["N"], config["n"]
    if kind == "power_iteration":
        opts = {k: config[k] for k in ("n_iter", "method", "krylov_dim") if k in config}
        study = power_iteration_study(
            sys, N, noise_std=config.get("noise_std"), snr=config.get("snr"), **opts
        )
    else:
        if "noise_std" not in config:
            raise InputError("study 'lrm_peak' needs noise_std")
        opts = {k: config[k] for k in ("n_window",) if k in config}
        if "orders" in config:
            opts["orders"] = tuple(config["orders"])
        study = lrm_peak_study(sys, N, noise_std=config["noise_std"], **opts)
    truth = config.get("truth", "hinf")
    if truth == "hinf":
        truth = float(hinf_norm(sys).gamma)
    elif truth == "none":
        truth = None
    elif not isinstance(truth, (int, float)) or isinstance(truth, bool):
        raise InputError(f'truth must be "hinf", "none" or a number, got {truth!r}')
    harness = {k: config[k] for k in ("batch_size", "chunk_size") if config.get(k) is not None}
    if config.get("checkpoint"):
        c = Path(config["checkpoint"])
        harness["checkpoint"] = c if c.is_absolute() else base / c
    key = jax.random.key(int(config.get("seed", 0)))
    return study, n, key, truth, MAIN_FIELD[kind], harness


def run_config(
    config: dict | str | os.PathLike,
    *,
    base_dir: str | os.PathLike | None = None,
    progress: bool = True,
    n_bootstrap: int = 1000,
    **overrides: Any,
) -> tuple[MonteCarloResult, Summary, str]:
    """Run the study of a config (dict or file path); ``overrides`` replace config settings.

    Parameters
    ----------
    config : dict or str or os.PathLike
        A dict of settings or the path of a ``.json`` / ``.toml`` file (the keys are those of
        :ref:`montecarlo-keys`).
    base_dir : str or os.PathLike or None, optional
        Directory that relative paths in the config refer to (default: the file's).
    progress : bool, optional
        Show the progress bar. Default True.
    n_bootstrap : int, optional
        Resamples of the bootstrap intervals of the summary. Default 1000.
    **overrides
        Settings that replace the file's (e.g. ``n=100``, ``checkpoint=...``); ``None``
        values are ignored. With ``distributed = true`` the process joins its SLURM / Open
        MPI job first (unless ``jax.distributed`` is initialized already), so call it before
        any JAX computation.

    Returns
    -------
    result : MonteCarloResult
        The realizations of the study, as :func:`run` returns them.
    summary : Summary
        Their statistics, the main field against the truth (``truth`` setting).
    field : str
        The main field's name: ``"gamma"`` (``power_iteration``) or ``"gamma_inter"``
        (``lrm_peak``).

    See Also
    --------
    load_config : reads the file into the dict this takes.
    run : the harness it calls.
    summarize : the summary it returns.
    power_iteration_study, lrm_peak_study : the studies it builds.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> cfg = {"study": "power_iteration", "system": "two_mass", "n": 32, "N": 128,
    ...        "n_iter": 5, "noise_std": 0.01}
    >>> res, summary, field = jh.montecarlo.run_config(cfg, progress=False, n_bootstrap=200)
    >>> field, res.results[field].shape, summary.fields[field].n
    ('gamma', (32,), 32)
    >>> round(summary.fields[field].truth, 3)  # the "hinf" truth of two_mass (SLICOT)
    1.447
    """
    from ._result import summarize
    from ._run import run

    if not isinstance(config, dict):
        path = Path(config)
        config = load_config(path)
        base_dir = path.parent if base_dir is None else base_dir
    config = {**config, **{k: v for k, v in overrides.items() if v is not None}}
    options = distributed_options(config)
    if options["distributed"]:
        import jax

        from ._distributed import initialize

        if not jax.distributed.is_initialized():  # before the truth touches a device
            initialize(distributed=True, timeout=options["timeout"])
    study, n, key, truth, field, harness = study_from_config(config, base_dir or ".")
    res = run(study, n, key=key, progress=progress, description=config["study"], **harness)
    # the MonteCarloResult, not its bare results: the study's labels name the status codes
    summary = summarize(res, truth=None if truth is None else {field: truth},
                        n_bootstrap=n_bootstrap)  # fmt: skip
    return res, summary, field
