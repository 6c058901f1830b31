"""A simulated rig: answers excitation files as a real-time target would, for tests and rehearsal.

It reads an excitation file, runs it through a plant (open loop; or, for Procedure 4, the
closed loop ``y = P_o (I + C P_o)^{-1} r`` with the campaign's controller, [O14] Procedure 4
step 2, Oomen et al. 2014), adds white measurement noise drawn from ``fold_in(PRNGKey(seed),
sequence)`` (so the answer to an experiment never depends on what happened before), and can
clip at a range or drop samples, to rehearse the campaign's validation of records.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np

from .._deprecation import keyword_only_after
from .._errors import InputError
from .._system import as_statespace
from .._system._statespace import SystemLike
from ._files import read_signals, write_signals

#: the largest excitation the rig reads (it trusts its own campaign, but not without bound)
_MAX_SAMPLES, _MAX_CHANNELS = 2**26, 256


class CampaignRig:
    """Answer campaign excitation files with simulated records.

    What ``jaxhinf campaign simulate`` runs: a stand-in for the real-time target, to rehearse
    a :class:`Campaign` (and its refusals of bad records) before the set-up is booked.

    Parameters
    ----------
    plant : StateSpace
        The system under test (``p x q``, discrete-time; anything :func:`as_statespace`
        takes; a saved system is read by :func:`load_system`).
    noise_std : float, optional
        Standard deviation of the white measurement noise on every output (default 0).
    seed : int, optional
        The noise seed; experiment ``k`` uses ``fold_in(PRNGKey(seed), k)`` (default 0).
    clip : float, optional
        Clip every output at ``+-clip`` (as a saturated ADC would).
    drop : int, optional
        Drop this many samples at the end of every record (as a lost buffer would; default 0).
    controller : StateSpace, optional
        A controller ``C`` (``q x p``): run the closed loop of [O14] Procedure 4 (step 2), the
        excitation being its reference ``r`` of [O14 (30)].

    See Also
    --------
    Campaign : the campaign whose excitation files it answers.
    CampaignSpec : the description the excitations follow (channels, ``dt``, length).
    load_system, save_system : the plant and controller as saved-system files.
    simulate : the simulation it runs in open loop.
    jaxhinf.robust.closed_loop_experiment : the closed loop it runs for Procedure 4.

    Examples
    --------
    >>> import os, tempfile, numpy as np, jaxhinf as jh
    >>> from jaxhinf._campaign._files import read_signals, write_signals
    >>> g = jh.StateSpace([[0.0]], [[1.0]], [[2.0]], [[0.0]], dt=0.1)  # a one-sample delay x2
    >>> with tempfile.TemporaryDirectory() as d:
    ...     exc, rec = os.path.join(d, "e.csv"), os.path.join(d, "r.csv")
    ...     write_signals(exc, {"campaign": "c", "sequence": 1, "dt": 0.1, "return": "r.csv",
    ...                         "return_channels": "y1"}, {"u1": [1.0, 0.0, 0.0]})
    ...     jh.CampaignRig(g).answer(exc, rec)
    ...     print(read_signals(rec, 3, 1).signals["y1"].tolist())
    [0.0, 2.0, 0.0]
    """

    @keyword_only_after(2, ("noise_std", "seed", "clip", "drop", "controller"))
    def __init__(
        self,
        plant: SystemLike,
        *,
        noise_std: float = 0.0,
        seed: int = 0,
        clip: float | None = None,
        drop: int = 0,
        controller: SystemLike | None = None,
    ):
        self.plant = as_statespace(plant)
        if self.plant.dt is None:
            raise InputError("plant: the rig samples; give a discrete-time plant")
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise InputError(f"noise_std must be >= 0, got {noise_std!r}")
        if clip is not None and not clip > 0:
            raise InputError(f"clip must be > 0, got {clip!r}")
        if not (isinstance(drop, int) and drop >= 0):
            raise InputError(f"drop must be an integer >= 0, got {drop!r}")
        self.noise_std, self.seed, self.clip, self.drop = float(noise_std), int(seed), clip, drop
        self.controller = None if controller is None else as_statespace(controller)

    def answer(self, excitation: str | os.PathLike, record: str | os.PathLike) -> None:
        """Read ``excitation``, simulate the experiment, write the record to ``record``.

        Parameters
        ----------
        excitation : str or Path
            An excitation file written by :meth:`Campaign.next_excitation` (its header gives
            the campaign, the sequence number, ``dt`` and the channels to return).
        record : str or Path
            Where to write the record (``Excitation.record``), atomically, with the header
            fields the campaign checks.
        """
        from .._simulate import simulate

        exc = read_signals(excitation, _MAX_SAMPLES, _MAX_CHANNELS)
        h = exc.header
        missing = [k for k in ("campaign", "sequence", "dt", "return_channels") if k not in h]
        if missing:
            raise InputError(f"{excitation}: not an excitation file (no {', '.join(missing)})")
        u = np.stack(list(exc.signals.values()))
        p, q = self.plant.shape
        outputs = [c for c in h["return_channels"].split(",") if c]
        if u.shape[0] != q or len(outputs) != p:
            raise InputError(f"{excitation}: {u.shape[0]} input and {len(outputs)} output "
                             f"channel(s), but the plant is {p}x{q}")  # fmt: skip
        if abs(h["dt"] - self.plant.dt) > 1e-9 * self.plant.dt:
            raise InputError(f"{excitation}: dt {h['dt']} s, but the plant is sampled at "
                             f"{self.plant.dt} s")  # fmt: skip
        key = jax.random.fold_in(jax.random.PRNGKey(self.seed), h["sequence"])
        if self.controller is None:
            y = np.asarray(simulate(self.plant, u))
            y = y + self.noise_std * np.asarray(jax.random.normal(key, y.shape))
        else:
            from ..robust import closed_loop_experiment

            loop = closed_loop_experiment(self.plant, self.controller, noise_std=self.noise_std,
                                          key=key)  # fmt: skip
            y = np.asarray(loop(u, key=key)[1])
        if self.clip is not None:
            y = np.clip(y, -self.clip, self.clip)
        if self.drop:
            y = y[:, : max(y.shape[1] - self.drop, 0)]
        header = {k: h[k] for k in ("campaign", "sequence", "dt")}
        for stale in Path(record).parent.glob(f".{Path(record).name}.*.tmp"):
            stale.unlink(missing_ok=True)  # of an earlier answer killed before its rename
        write_signals(record, header, dict(zip(outputs, y)))
