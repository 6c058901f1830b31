"""``Campaign``: a measurement campaign in a directory, one experiment at a time, through files.

[O14] = Oomen, van der Maas, Rojas, Hjalmarsson (IEEE TCST 2014).

The library side of ``jaxhinf campaign``: ``next_excitation`` writes the file the rig applies,
``tell`` reads back what it measured, validates it and advances the estimate, ``summary`` and
``report`` say where the estimate stands. Power campaigns keep their state as the library's
:class:`~jaxhinf.PowerIteration` (``DIR/state.npz``): ``PowerIteration.load`` resumes a campaign
the command line started and the command line resumes one the library saved.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from .._errors import InputError, OrderError, token
from .._power import STATUS_MESSAGES, PowerIteration
from .._status import status_word
from .._system._statespace import SystemLike
from ._files import read_signals, validate_record, write_signals
from ._spec import CampaignSpec
from ._store import (
    ACCEPTED,
    CONTROLLER,
    JSON_LIMITS,
    LOCK,
    MODEL,
    PROGRESS,
    SPEC,
    STATE,
    CampaignDirectory,  # fmt: skip
)
from ._systems import load_system, save_system


class Excitation(NamedTuple):
    """What :meth:`Campaign.next_excitation` wrote.

    Attributes
    ----------
    sequence : int
        The experiment's number (1, 2, ...).
    path : Path
        The excitation file the rig applies.
    record : Path
        The file the rig must write its record to.
    channels : tuple of str
        The channels the record must hold.
    """

    sequence: int
    path: object
    record: object
    channels: tuple


class Campaign:
    """A measurement campaign in directory ``path`` ([O14] Procedures 1, 2, 4, or multisines
    for local models), driven through excitation and record files.

    Create one with :meth:`create` (``jaxhinf campaign init``); ``Campaign(path)`` opens an
    existing one. Every method that changes the directory holds its lock (a second writer is
    refused) and changes it atomically: a process killed at any point leaves a campaign that
    resumes with nothing lost or repeated.

    Parameters
    ----------
    path : str or Path
        The directory of a campaign made by :meth:`create`. Its ``campaign.json`` is read and
        checked, and so is its state: a state of another campaign, or a description changed
        since init, is refused (:class:`~jaxhinf.InputError`, naming the file).

    Attributes
    ----------
    spec : CampaignSpec
        The campaign's description, as read from ``campaign.json``.

    See Also
    --------
    CampaignSpec : what a campaign measures and how (``campaign.json``).
    CampaignRig : a simulated rig that answers the excitation files, to rehearse a campaign.
    load_system, save_system : the controller and nominal-model files of Procedure 4.
    PowerIteration : the state of a power campaign (``DIR/state.npz``), to resume or inspect.
    power_iteration : the same iteration in one call, on a system simulated in Python.
    hinf_norm : the model-based truth, to compare a rehearsal's estimate with.

    Notes
    -----
    The command line drives the same directory (``jaxhinf campaign init``, ``next``, ``tell``,
    ``status``, ``report``, and ``simulate``, ``systems``, ``watch``): :doc:`/concepts/cli`
    describes every command, with complete sessions.

    A power campaign runs the time-reversal power iteration [1]_ of [O14] Procedure 1 (SISO,
    estimator [O14 (17)]), Procedure 2 (MIMO, [O14 (22)]) or Procedure 4 (on ``Delta_o``
    [O14 (29)] through the closed loop, [O14 (30)-(31)]), every input scaled to the constraint
    [O14 (23)]; a multisine campaign collects the periodic records that
    :func:`hinf_from_records` turns into the local-model estimate.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       Procedures 1, 2 and 4, (17), (22), (23), (29)-(31).

    Examples
    --------
    >>> import tempfile, jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01)
    >>> spec = jh.CampaignSpec.power("demo", 1, 1, 1, 64, 0.01, n_iter=5)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     c = jh.Campaign.create(d, spec)
    ...     exc = c.next_excitation()                       # the file the rig applies ...
    ...     jh.CampaignRig(g).answer(exc.path, exc.record)  # (a simulated rig here)
    ...     told = c.tell(exc.record)                       # ... and the record it wrote back
    ...     state = jh.PowerIteration.load(f"{d}/state.npz")  # the state, the library's class
    ...     print(told, exc.record.name, c.waiting(), state.n_experiments)
    1 rec-0001.csv 2 1
    """

    def __init__(self, path: str | os.PathLike):
        self.directory = cd = CampaignDirectory(path)
        cd.check_exists()
        with cd.locked(shared=True):
            data = cd.read_bytes(SPEC, JSON_LIMITS[SPEC])
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise InputError(f"{cd.file(SPEC)}: not UTF-8 text (byte {err.start})") from None
        self.spec = CampaignSpec.from_json(text, str(cd.file(SPEC)))
        #: the campaign id and the hash of its description, as the state must carry them
        self.meta = {"campaign": self.spec.id, "spec_sha256": spec_sha256(self.spec)}
        self._accepted()  # refuse at once a state of another campaign or another description

    # ------------------------------------------------------------------ creation
    @classmethod
    def create(cls, path: str | os.PathLike, spec: CampaignSpec,
               controller: SystemLike | str | os.PathLike | None = None,
               model: SystemLike | str | os.PathLike | None = None) -> Campaign:  # fmt: skip
        """Start a campaign described by ``spec`` in the (new or empty) directory ``path``.

        Procedure 4 needs the ``controller`` C implemented on the rig and the nominal ``model``
        P^ (systems or saved-system files): the rig's excitation is the reference of
        [O14 (30)], its record the plant output from which [O14 (31)] gives the output of
        ``Delta_o``.

        Everything is checked before the directory is touched (the specification, the
        systems and the power iteration are built in memory first); an init that fails all
        the same removes what it made, so that the same init can be run again.

        Parameters
        ----------
        path : str or Path
            The campaign's directory: new (it is made, with its parents) or empty.
        spec : CampaignSpec
            What the campaign measures (:meth:`CampaignSpec.power`,
            :meth:`CampaignSpec.multisine`); checked first.
        controller, model : StateSpace or str or Path, optional
            Procedure 4 only (and needed there): the controller ``C`` (``q x p``) and the
            nominal model ``P^`` (``p x q``), as systems or saved-system files
            (:func:`save_system`), sampled at ``spec.dt``.

        Returns
        -------
        campaign : Campaign
            The new campaign, opened, waiting for experiment 1.

        Raises
        ------
        InputError
            An invalid ``spec``, systems that do not fit it, or a directory that is not empty.
        """
        spec = spec.checked()
        if (spec.procedure == 4) != (controller is not None and model is not None):
            raise InputError("--controller and --model are needed for --procedure 4, and only there")
        systems = {}
        if spec.procedure == 4:
            C, P_hat = (load_system(s) if isinstance(s, str | bytes) or hasattr(s, "__fspath__")
                        else s for s in (controller, model))  # fmt: skip
            _check_procedure4(spec, C, P_hat)
            systems = {CONTROLLER: C, MODEL: P_hat}
        meta = {"campaign": spec.id, "spec_sha256": spec_sha256(spec)}
        est = _new_iteration(spec) if spec.kind == "power" else None
        cd = CampaignDirectory(path)
        _check_empty(cd)
        # the directories this init creates (DIR and missing parents), removed if it fails
        created = [p for p in (cd.path, *cd.path.parents) if not os.path.lexists(p)]
        cd.path.mkdir(parents=True, exist_ok=True)
        lock_made = not os.path.lexists(cd.file(LOCK))
        made, subdirectories, owned = [], [], False
        try:
            with cd.locked(creating=True):
                _check_empty(cd)  # again, under the lock: a second init at the same time
                owned = True  # from here on, what is in the directory is this init's
                subdirectories = cd.make_subdirectories()
                for name, system in systems.items():
                    made.append(name)
                    save_system(cd.file(name), system)
                if est is not None:
                    made.append(STATE)
                    est.save(cd.file(STATE), meta=meta)
                else:
                    made.append(PROGRESS)
                    cd.write_json(PROGRESS, {"accepted": 0, **meta})
                made.append(SPEC)
                cd.write_bytes(SPEC, spec.to_json().encode())  # last: a campaign exists once its spec does
        except BaseException:
            # a second init holding the lock, or one that finished first, keeps its files
            _undo_init(cd, made, subdirectories, lock_made and owned, created)
            raise
        return cls(path)

    @staticmethod
    def new_id() -> str:
        """A fresh random campaign id (16 hex digits).

        Returns
        -------
        id : str
            16 random hexadecimal digits (``secrets.token_hex(8)``), for :class:`CampaignSpec`.
        """
        return secrets.token_hex(8)

    # ------------------------------------------------------------------ progress
    def iteration(self) -> PowerIteration:
        """The power campaign's :class:`~jaxhinf.PowerIteration`, as last saved; refused
        (one line naming the file) unless it is this campaign's state for this very
        description: the campaign id and the hash of ``campaign.json`` it was saved with.

        Returns
        -------
        iteration : PowerIteration
            The iteration after the experiments told so far (``iteration.result()`` is the
            estimate, ``n_experiments`` the records accepted).

        Raises
        ------
        OrderError
            For a multisine campaign (it has no power iteration).
        InputError
            A missing state, or one of another campaign or another description.
        """
        if self.spec.kind != "power":
            raise OrderError("a multisine campaign has no power iteration")
        path = self.directory.check_file(STATE)
        try:
            est = PowerIteration.load(path)
        except FileNotFoundError:
            raise InputError(f"{path}: missing; the campaign directory is incomplete") from None
        self._check_meta(path, est.meta)
        return est

    def _check_meta(self, path, meta: dict) -> None:
        """The state at ``path`` carries this campaign's id and the hash of its description."""
        cid = meta.get("campaign")
        if cid is None:
            raise InputError(f"{path}: carries no campaign id; not the state of a campaign "
                             "(or of one begun before states carried their campaign's id: "
                             "start it again)")  # fmt: skip
        if cid != self.spec.id:
            raise InputError(f"{path}: the state of campaign {token(cid)}, not of this campaign "
                             f"{token(self.spec.id)} (restore this campaign's file)")  # fmt: skip
        if meta.get("spec_sha256") != self.meta["spec_sha256"]:
            raise InputError(f"{self.directory.file(SPEC)}: changed since init (its hash is not "
                             f"the one in {Path(path).name}); restore the description the "
                             "campaign was started with")  # fmt: skip

    def _accepted(self) -> int:
        if self.spec.kind == "power":
            return self.iteration().n_experiments
        path = self.directory.file(PROGRESS)
        n = self.directory.read_json(PROGRESS)
        total = self.spec.n_multisine_experiments
        if not (isinstance(n, dict) and set(n) <= {"accepted", "campaign", "spec_sha256"}
                and isinstance(n.get("accepted"), int) and not isinstance(n["accepted"], bool)
                and 0 <= n["accepted"] <= total):  # fmt: skip
            raise InputError(f"{path}: not a valid progress file")
        self._check_meta(path, n)
        return n["accepted"]

    @property
    def done(self) -> bool:
        """True once no more experiments are needed (a stopping rule fired, or every multisine
        experiment was measured)."""
        if self.spec.kind == "power":
            return self.iteration().done
        return self._accepted() == self.spec.n_multisine_experiments

    @property
    def sequence(self) -> int:
        """The number of the experiment the campaign waits for (experiments told + 1)."""
        return self._accepted() + 1

    def waiting(self) -> int | None:
        """The number of the experiment waited for, ``None`` once the campaign has finished
        (one read of the state: ``done`` and ``sequence`` in one).

        Returns
        -------
        sequence : int or None
            The experiment's number (1, 2, and so on), or ``None`` when no experiment waits.
        """
        if self.spec.kind == "power":
            est = self.iteration()
            return None if est.done else est.n_experiments + 1
        n = self._accepted()
        return None if n == self.spec.n_multisine_experiments else n + 1

    # ------------------------------------------------------------------ the two steps
    def next_excitation(self) -> Excitation:
        """Write the excitation of the experiment waited for (again, identically, if it was
        written before) and say which record the rig must return.

        For Procedure 4 the file holds the loop's reference ``r`` of [O14 (30)], not the
        input of ``Delta_o``.

        Returns
        -------
        excitation : Excitation
            ``sequence`` (the experiment's number), ``path`` (the excitation file, in
            ``spec.file_format``), ``record`` (the file the rig must write) and ``channels``
            (the channel names the record must hold).

        Raises
        ------
        OrderError
            When the campaign has finished.
        """
        s, cd = self.spec, self.directory
        with cd.locked():
            est, seq = self._waiting(f"{cd.path}: the campaign has finished; write its report")
            u = self._excitation_signals(est, seq)
            path, record = cd.excitation(seq, s.file_format), cd.record(seq, s.file_format)
            header = {"campaign": s.id, "sequence": seq, "dt": float(s.dt),
                      "return": record.name, "return_channels": ",".join(s.record_channels)}  # fmt: skip
            cd.remove_stale_temporaries()
            write_signals(path, header, dict(zip(s.excitation_channels, u)))
        return Excitation(seq, path, record, s.record_channels)

    def tell(self, record: str | os.PathLike) -> int:
        """Validate the rig's record of the experiment waited for and advance; returns its
        sequence number. A refused record leaves the directory unchanged: the new state is
        computed in memory before anything is written.

        Parameters
        ----------
        record : str or Path
            The record the rig wrote (``Excitation.record``): its header must name this
            campaign and experiment and the sample time; its channels, length and range are
            checked (a record that reaches ``spec.output_range`` is clipped and refused).

        Returns
        -------
        sequence : int
            The number of the experiment accepted.

        Raises
        ------
        OrderError
            When the campaign has finished.
        InputError
            A record of another campaign or experiment, or one that fails a check.
        """
        s, cd = self.spec, self.directory
        with cd.locked():
            est, seq = self._waiting(f"{record}: the campaign has finished; no experiment waits")
            rec = read_signals(record, s.samples_per_record, s.n_inputs + s.n_outputs)
            y = validate_record(
                str(record), rec, campaign=s.id, sequence=seq, dt=s.dt,
                channels=s.record_channels, allowed=s.excitation_channels,
                n_samples=s.samples_per_record, output_range=s.output_range,
            )  # fmt: skip
            if s.kind == "power":
                est.ask()  # the state machine's protocol: the input of what is told
                est.tell(self._iteration_output(est, y))  # in memory; nothing written yet
            accepted = cd.accepted(seq)
            cd.remove_stale_temporaries()
            # the accepted copy first, then the commit (one rename; see _store)
            write_signals(accepted, rec.header, dict(zip(s.record_channels, y)))
            if s.kind == "power":
                est.save(cd.file(STATE), meta=self.meta)
            else:
                cd.write_json(PROGRESS, {"accepted": seq, **self.meta})
        return seq

    def _waiting(self, finished: str):
        """``(power iteration or None, sequence number)`` of the experiment waited for."""
        if self.spec.kind == "power":
            est = self.iteration()
            if est.done:
                raise OrderError(finished)
            return est, est.n_experiments + 1
        if self.done:
            raise OrderError(finished)
        return None, self.sequence

    def _excitation_signals(self, est: PowerIteration | None, seq: int) -> np.ndarray:
        s = self.spec
        if s.kind == "multisine":
            return np.asarray(multisine_design(s).u[seq - 1])
        u = np.asarray(est.ask())
        if s.procedure == 4:  # the reference r = (D^ + C N^) u_Delta of [O14 (30)]
            captured = []

            def loop(r):  # the rig is not run here: only r is wanted
                captured.append(r)
                return np.zeros(r.shape[:-2] + (s.n_outputs, r.shape[-1]))

            self._procedure4(loop)(u)
            return np.asarray(captured[0])
        return u

    def _iteration_output(self, est: PowerIteration, y: np.ndarray) -> np.ndarray:
        """What the power iteration is told: the record itself, or for Procedure 4 the output
        of ``Delta_o``, ``D_c^{-1} (y - P^ (I + C P^)^{-1} r)`` of [O14 (31)]."""
        if self.spec.procedure != 4:
            return y
        return np.asarray(self._procedure4(lambda r: y)(np.asarray(est.ask())))

    def _procedure4(self, loop):
        from ..robust import DualYoulaExperiment

        C = load_system(self.directory.check_file(CONTROLLER))
        P_hat = load_system(self.directory.check_file(MODEL))
        # numpy filters: one record from Python, nothing to compile (issue 28, item 1)
        return DualYoulaExperiment(P_hat, C, loop, method="numpy")

    # ------------------------------------------------------------------ results
    def accepted_records(self) -> np.ndarray:
        """The accepted records, ``(n_accepted, p, samples)``, in sequence order.

        Returns
        -------
        records : numpy.ndarray
            Shape ``(n_accepted, p, samples)``: the outputs of every accepted experiment, as
            the rig measured them (for Procedure 4 the plant outputs, not those of
            ``Delta_o``).
        """
        s = self.spec
        out = []
        for k in range(1, self._accepted() + 1):
            with self.directory.open_file(f"rec-{k:04d}.npz", ACCEPTED) as f:
                rec = read_signals(f, s.samples_per_record, s.n_outputs)
            out.append(np.stack([rec.signals[c] for c in s.record_channels]))
        return np.stack(out) if out else np.zeros((0, s.n_outputs, s.samples_per_record))

    def summary(self) -> dict:
        """Where the campaign stands: the estimate, whether it has converged (``converged``,
        ``error_estimate``, ``warnings``: sentences naming what could make it wrong, as
        :attr:`PowerIterationResult.warnings`), its history, the dominant frequency (and whether
        it has settled) and directions, experiments and samples used (power campaigns), or the
        multisine's progress.

        Returns
        -------
        summary : dict
            JSON-ready values: ``campaign``, ``kind``, ``procedure``, the sizes and ``dt``; for
            a power campaign ``gamma`` (and ``dB``), ``converged``, ``error_estimate``,
            ``history``, ``frequency_hz``, the directions, ``n_experiments``, ``done``,
            ``status`` and ``warnings``; for a multisine campaign the experiments measured
            and needed: what ``jaxhinf campaign status`` prints and ``report.json`` holds.
        """
        s = self.spec
        base = {"campaign": s.id, "kind": s.kind, "procedure": s.procedure,
                "n_inputs": s.n_inputs, "n_outputs": s.n_outputs, "N": s.N, "dt": s.dt}  # fmt: skip
        if s.kind == "multisine":
            n = self._accepted()
            return base | {"n_experiments": n, "experiments_needed": s.n_multisine_experiments,
                           "n_samples": n * s.samples_per_record,
                           "done": n == s.n_multisine_experiments,
                           "bins": [s.bins[0], s.bins[-1]], "periods": s.periods,
                           "design": s.design}  # fmt: skip
        est = self.iteration()
        r = est.result()  # one load: done and n_experiments below come from the same state
        history = np.asarray(r.history)
        seen = np.isfinite(history)
        status = int(r.status)
        stable = bool(r.frequency_stable)
        out = base | {
            "method": s.method,
            "gamma": float(r.gamma),
            "dB": float(20 * np.log10(r.gamma)) if r.gamma > 0 else None,  # JSON has no -inf
            "converged": bool(r.converged),
            "error_estimate": _finite_or_none(r.error_estimate),
            "relative_change": _finite_or_none(r.relative_change),
            "history": [float(h) for h in history[seen]],
            "frequency_hz": float(r.frequency_hz),
            "frequency_stable": stable,
            "frequency_history_hz": [float(w / (2 * np.pi * s.dt))
                                     for w in np.asarray(r.frequency_history)[seen]],
            "shortfall": float(r.shortfall),
            "input_direction": np.asarray(r.input_direction).tolist(),
            "output_direction": np.asarray(r.output_direction).tolist(),
            "n_iterations": int(r.n_iterations),
            "n_experiments": est.n_experiments,
            "n_samples": est.n_experiments * s.N,
            "max_iterations": s.n_iter,
            "done": est.done,
            "status": status_word(status),
            "stopped_by": STATUS_MESSAGES[status] if est.done else None,
            "warnings": list(r.warnings) if int(r.n_iterations) else [],
        }  # fmt: skip
        if s.method == "paper" and s.n_inputs * s.n_outputs == 1:
            # Procedure 1's published estimator (17), for comparison with the reported ratio
            out["paper_history"] = [float(h) for h in np.asarray(r.paper_history)[seen]]
        return out


def _finite_or_none(x) -> float | None:
    """A float for JSON: ``None`` for inf/nan (JSON has neither)."""
    x = float(x)
    return x if np.isfinite(x) else None


def spec_sha256(spec: CampaignSpec) -> str:
    """The hash of a campaign's description (of its canonical JSON: an edit that changes no
    field, such as re-indenting, keeps it), which the state carries."""
    return hashlib.sha256(spec.to_json().encode()).hexdigest()


def _check_empty(cd: CampaignDirectory) -> None:
    """A campaign starts in a new or empty directory (a lock file alone counts as empty)."""
    if not os.path.lexists(cd.path):
        return
    if not cd.path.is_dir():
        raise InputError(f"{cd.path}: not a directory")
    if any(name != LOCK for name in os.listdir(cd.path)):
        raise InputError(f"{cd.path}: not empty; a campaign starts in a new or empty directory"
                         + ("" if os.path.lexists(cd.file(SPEC)) else " (an interrupted init? "
                            "remove the directory and run init again)"))  # fmt: skip


def _undo_init(cd, made, subdirectories, lock_made, created) -> None:
    """Remove what a failed init made, in reverse: its files (and their temporaries), its
    subdirectories, its lock, the directories it created."""
    if made or subdirectories:
        with contextlib.suppress(OSError, InputError):
            cd.remove_stale_temporaries()
        with contextlib.suppress(OSError, InputError):
            cd.remove(made[::-1], subdirectories[::-1])
    if lock_made:
        with contextlib.suppress(OSError):
            os.unlink(cd.file(LOCK))
    for d in created:  # deepest first; only if empty, so nothing else is ever removed
        with contextlib.suppress(OSError):
            os.rmdir(d)


def json_obj(spec: CampaignSpec) -> dict:
    """``campaign.json``'s content for ``spec``."""
    import json

    return json.loads(spec.to_json())


def _new_iteration(spec: CampaignSpec) -> PowerIteration:
    """The power iteration a campaign starts from: white noise from ``PRNGKey(seed)`` (as in
    [O14] Sec. V-C), so ``power_iteration`` with ``u0 = normal(PRNGKey(seed), (q, N))``
    runs the same experiments."""
    return PowerIteration(
        spec.n_inputs, spec.n_outputs, spec.N, method=spec.method, n_iter=spec.n_iter,
        key=jax.random.PRNGKey(spec.seed), constraint=spec.constraint, level=spec.level,
        dt=spec.dt,
    )  # fmt: skip


def multisine_design(spec: CampaignSpec):
    """The multisine of a multisine campaign (random phases from ``PRNGKey(seed)``)."""
    from .._signals import multisine

    return multisine(spec.N, np.asarray(spec.bins), n_inputs=spec.n_inputs, design=spec.design,
                     n_periods=spec.periods, rms=spec.rms, key=jax.random.PRNGKey(spec.seed))  # fmt: skip


def _check_procedure4(spec: CampaignSpec, C, P_hat) -> None:
    p, q = P_hat.shape
    if (q, p) != (spec.n_inputs, spec.n_outputs):
        raise InputError(f"--model is {p}x{q} (outputs x inputs), but --inputs {spec.n_inputs} "
                         f"--outputs {spec.n_outputs}")  # fmt: skip
    if C.shape != (q, p):
        raise InputError(f"--controller must be {q}x{p} (plant inputs x outputs), got "
                         f"{C.shape[0]}x{C.shape[1]}")  # fmt: skip
    for what, sys in (("--controller", C), ("--model", P_hat)):
        if abs(sys.dt - spec.dt) > 1e-9 * spec.dt:
            raise InputError(f"{what}: sample time {sys.dt} s, but --dt {spec.dt}")
