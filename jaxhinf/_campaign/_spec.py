"""The campaign description (``campaign.json``): what is measured, how, and its validation.

Two kinds of campaign:

- ``"power"``: the time-reversal power iterations of Oomen et al. (2014) [O14], Procedure 1
  (SISO, estimator [O14 (17)]), Procedure 2 (MIMO, estimator [O14 (22)]) or Procedure 4
  (Procedure 2 on ``Delta_o`` of [O14 (29)] through the closed loop, [O14 (30)-(31)]), every
  experiment's input scaled to the constraint [O14 (23)]. The iteration's state is the
  library's :class:`~jaxhinf.PowerIteration`.
- ``"multisine"``: periodic multisines (orthogonal or zippered MIMO design) for the local
  rational models and the inter-grid peak of Tacx & Oomen, as ``jaxhinf estimate`` computes.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence

from .._errors import InputError, token

FORMAT = "jaxhinf.Campaign/1"
PROCEDURES = (1, 2, 4)
METHODS = ("paper", "lanczos")
#: command-line names of the constraints of [O14 (23)] -> the library's names (the same since
#: "power" became "rms"; a campaign.json written before says "power", read as "rms")
CONSTRAINTS = {"energy": "energy", "rms": "rms", "amplitude": "amplitude"}
FILE_FORMATS = ("csv", "mat", "npz")
MIMO_DESIGNS = ("orthogonal", "zippered")
#: most samples one experiment may have (a record is read into memory whole)
MAX_SAMPLES = 2**26


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """Everything ``jaxhinf campaign init`` fixed; written once to ``campaign.json``.

    A frozen dataclass: build one with :meth:`power` ([O14] Procedures 1, 2, 4 [1]_) or
    :meth:`multisine` (periodic records for local models), which check it; :class:`Campaign`
    creates a campaign from it, and reads it back from ``campaign.json`` (:meth:`from_json`).

    Attributes
    ----------
    id : str
        Random identifier written into every excitation and expected back in every record
        (:meth:`Campaign.new_id`).
    kind : {"power", "multisine"}
        The kind of campaign: power iterations or multisines.
    procedure : int or None
        1, 2 or 4 (power campaigns), ``None`` for multisine.
    n_inputs, n_outputs : int
        ``q`` and ``p`` of the system under test (for Procedure 4 those of the plant: the rig
        applies ``q`` references and returns ``p`` measured outputs).
    N : int
        Samples per experiment (multisine: per period).
    dt : float
        Sample time in seconds.
    method : {"paper", "lanczos"}
        The power iteration's estimator (see :class:`jaxhinf.PowerIteration`; default
        ``"paper"``).
    n_iter : int
        Iterations of the power iteration, at most (default 20).
    constraint : {"energy", "rms", "amplitude"}
        The library's name of the input constraint [O14 (23)] (default ``"energy"``).
    level : float or None
        The constraint's level (``None``, the default: experiments keep the
        energy/rms/amplitude of the initial input).
    seed : int
        The seed of the initial white-noise input (power) or of the multisine's random
        phases (default 0).
    file_format : {"csv", "mat", "npz"}
        The format of excitations and records (default ``"csv"``).
    excitation_channels, record_channels : tuple of str
        Channel names in the files.
    output_range : float or None
        The rig's declared measurement range: a record reaching it is clipped (and refused).
    bins : tuple of int
        The multisine's excited lines.
    periods : int
        The multisine's periods per record (1 for a power campaign).
    design : {"orthogonal", "zippered"}
        The multisine's MIMO design.
    rms : float
        The multisine's rms of every input (default 1).

    See Also
    --------
    Campaign : the campaign run from this description.
    CampaignRig : a simulated rig that answers its excitations.
    PowerIteration : the iteration a power campaign runs ([O14] Procedures 1, 2, 4).
    jaxhinf.multisine : the excitation of a multisine campaign.
    hinf_from_records : the estimate from a multisine campaign's records.

    Notes
    -----
    On the command line ``jaxhinf campaign init`` builds it from its options (``--procedure``,
    ``--inputs``, ``--samples``, ``--dt``, ``--design multisine`` ...; the option names are
    those in its error messages); :doc:`/concepts/cli` describes them and the campaign's
    files.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       Procedures 1, 2 and 4, (17), (22), (23), (29)-(31).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> s = jh.CampaignSpec.power("abc", 2, 2, 2, 256, 0.001)
    >>> jh.CampaignSpec.from_json(s.to_json()) == s, s.excitation_channels
    (True, ('u1', 'u2'))
    """

    id: str
    kind: str
    procedure: int | None
    n_inputs: int
    n_outputs: int
    N: int
    dt: float
    method: str = "paper"
    n_iter: int = 20
    constraint: str = "energy"
    level: float | None = None
    seed: int = 0
    file_format: str = "csv"
    excitation_channels: tuple = ()
    record_channels: tuple = ()
    output_range: float | None = None
    bins: tuple = ()
    periods: int = 1
    design: str = "orthogonal"
    rms: float = 1.0

    @classmethod
    def power(
        cls, id: str, procedure: int, q: int, p: int, N: int, dt: float, **kw
    ) -> CampaignSpec:
        """A power campaign ([O14] Procedure 1, 2 or 4) with default channel names.

        Parameters
        ----------
        id : str
            The campaign id (alphanumeric, at most 64 characters).
        procedure : {1, 2, 4}
            [O14] Procedure 1 (SISO), 2 (MIMO) or 4 (on ``Delta_o`` in closed loop).
        q, p : int
            Inputs and outputs of the system under test (of the plant for Procedure 4).
        N : int
            Samples per experiment.
        dt : float
            Sample time in seconds.
        **kw
            The other fields: ``method``, ``n_iter``, ``constraint``, ``level``, ``seed``,
            ``file_format``, ``output_range`` and the channel names (default ``u1 ..``, or
            ``r1 ..`` for Procedure 4, and ``y1 ..``).

        Returns
        -------
        spec : CampaignSpec
            The description, checked (:meth:`checked`).
        """
        ref = "r" if procedure == 4 else "u"  # Procedure 4 excites the loop's reference (30)
        kw.setdefault("excitation_channels", tuple(f"{ref}{i + 1}" for i in range(q)))
        kw.setdefault("record_channels", tuple(f"y{j + 1}" for j in range(p)))
        return cls(id, "power", procedure, q, p, N, dt, **kw).checked()

    @classmethod
    def multisine(
        cls,
        id: str,
        q: int,
        p: int,
        N: int,
        dt: float,
        bins: Sequence[int],
        periods: int,
        design: str,
        **kw,
    ) -> CampaignSpec:
        """A multisine campaign (local models, as ``jaxhinf estimate``).

        Parameters
        ----------
        id : str
            The campaign id (alphanumeric, at most 64 characters).
        q, p : int
            Inputs and outputs of the system under test.
        N : int
            Samples per period.
        dt : float
            Sample time in seconds.
        bins : sequence of int
            The excited lines, increasing, in ``1 .. (N - 1) // 2``.
        periods : int
            Periods per record (the first is discarded as a transient by the estimate).
        design : {"orthogonal", "zippered"}
            The MIMO design: ``q`` experiments (orthogonal) or one (zippered lines).
        **kw
            The other fields: ``rms``, ``seed``, ``file_format``, ``output_range`` and the
            channel names (default ``u1 ..`` and ``y1 ..``).

        Returns
        -------
        spec : CampaignSpec
            The description, checked (:meth:`checked`).
        """
        kw.setdefault("excitation_channels", tuple(f"u{i + 1}" for i in range(q)))
        kw.setdefault("record_channels", tuple(f"y{j + 1}" for j in range(p)))
        spec = cls(id, "multisine", None, q, p, N, dt, bins=tuple(int(b) for b in bins),
                   periods=periods, design=design, **kw)  # fmt: skip
        return spec.checked()

    @property
    def n_multisine_experiments(self) -> int:
        """Experiments of a multisine campaign: ``q`` (orthogonal) or one (zippered)."""
        return self.n_inputs if self.design == "orthogonal" else 1

    @property
    def samples_per_record(self) -> int:
        """Samples of one record: ``N`` (power), ``N * periods`` (multisine)."""
        return self.N * (self.periods if self.kind == "multisine" else 1)

    def checked(self) -> CampaignSpec:
        """``self`` if it is a campaign jaxhinf can run, else an :class:`InputError` naming the
        option that is wrong (the command line's names).

        Returns
        -------
        spec : CampaignSpec
            ``self``, unchanged.

        Raises
        ------
        InputError
            The first field that is wrong, by its command-line option (``--samples``,
            ``--procedure`` ...).
        """

        def bad(msg):
            raise InputError(msg)

        def positive_int(name, v):
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                bad(f"{name} must be a positive integer, got {token(v)}")

        if not isinstance(self.id, str) or not self.id.isalnum() or len(self.id) > 64:
            bad(f"campaign id must be alphanumeric, at most 64 characters, got {token(self.id)}")
        if self.kind not in ("power", "multisine"):
            bad(f"kind must be 'power' or 'multisine', got {token(self.kind)}")
        positive_int("--inputs", self.n_inputs)
        positive_int("--outputs", self.n_outputs)
        positive_int("--samples", self.N)
        positive_int("--iterations", self.n_iter)
        positive_int("--periods", self.periods)
        if self.samples_per_record > MAX_SAMPLES:
            bad(f"--samples: records of {self.samples_per_record} samples are too long "
                f"(at most {MAX_SAMPLES})")  # fmt: skip
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            bad(f"--dt must be a positive number of seconds, got {token(self.dt)}")
        if self.file_format not in FILE_FORMATS:
            bad(f"--format must be one of {', '.join(FILE_FORMATS)}, got {token(self.file_format)}")
        if self.output_range is not None and not (
            isinstance(self.output_range, int | float) and self.output_range > 0
        ):
            bad(f"--range must be a positive number, got {token(self.output_range)}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            bad(f"--seed must be an integer >= 0, got {token(self.seed)}")
        for what, names, n in (("--input-names", self.excitation_channels, self.n_inputs),
                               ("--output-names", self.record_channels, self.n_outputs)):  # fmt: skip
            if not all(isinstance(c, str) for c in names):
                bad(f"{what}: channel names must be strings, got {token(list(names))}")
            if len(names) != n or len(set(names)) != n:
                bad(f"{what} must give {n} distinct channel names, got {token(list(names))}")
            for c in names:
                if not (isinstance(c, str) and c.isidentifier()):
                    bad(f"{what}: channel name {token(c)} must be a letter or _ followed by letters, "
                        "digits or _ (a MATLAB and CSV column name)")  # fmt: skip
        if set(self.excitation_channels) & set(self.record_channels):
            bad("--input-names and --output-names must differ")
        if self.kind == "power":
            self._check_power(bad)
        else:
            self._check_multisine(bad)
        return self

    def _check_power(self, bad):
        if self.procedure not in PROCEDURES:
            bad(f"--procedure must be 1, 2 or 4, got {token(self.procedure)}")
        siso = self.n_inputs == 1 and self.n_outputs == 1
        if self.procedure == 1 and not siso:
            bad(f"--procedure 1 is for SISO systems (Procedure 1, estimator (17)); with "
                f"--inputs {self.n_inputs} --outputs {self.n_outputs} use --procedure 2")  # fmt: skip
        if self.procedure == 2 and siso:
            bad("--procedure 2 is the MIMO procedure (estimator (22)); a 1x1 system is "
                "--procedure 1")  # fmt: skip
        if self.method not in METHODS:
            bad(f"--method must be one of {', '.join(METHODS)}, got {token(self.method)}")
        if self.constraint not in CONSTRAINTS.values():
            bad(f"--constraint must be one of {', '.join(CONSTRAINTS)}, got {token(self.constraint)}")
        if self.level is not None and not (
            isinstance(self.level, int | float) and math.isfinite(self.level) and self.level > 0
        ):
            bad(f"--constraint LEVEL must be a positive number, got {token(self.level)}")

    def _check_multisine(self, bad):
        if self.procedure is not None:
            bad("--design multisine and --procedure exclude each other")
        if self.design not in MIMO_DESIGNS:
            bad(f"--mimo must be one of {', '.join(MIMO_DESIGNS)}, got {token(self.design)}")
        b = self.bins
        if not b or any(not isinstance(k, int) for k in b) or list(b) != sorted(set(b)):
            bad(f"the excited lines must be increasing integers, got {token(list(b)[:5])}")
        if b[0] < 1 or 2 * b[-1] >= self.N:
            bad(f"the excited lines must lie in 1..{(self.N - 1) // 2} (below Nyquist for "
                f"--samples {self.N}), got {b[0]}..{b[-1]}")  # fmt: skip
        if self.design == "zippered" and len(b) < self.n_inputs:
            bad(f"a zippered design needs at least {self.n_inputs} lines, got {len(b)}")
        if not (isinstance(self.rms, int | float) and math.isfinite(self.rms) and self.rms > 0):
            bad(f"--rms must be a positive number, got {token(self.rms)}")

    # ------------------------------------------------------------------ persistence
    def to_json(self) -> str:
        """The canonical ``campaign.json`` text (its hash identifies the description).

        Returns
        -------
        text : str
            Indented JSON with a ``format`` field and every attribute (tuples as lists).
        """
        d = dataclasses.asdict(self)
        d = {"format": FORMAT, **{k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}}
        return json.dumps(d, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str, name: str = "campaign.json") -> CampaignSpec:
        """Parse and validate ``campaign.json`` (untrusted: every field is checked).

        Parameters
        ----------
        text : str
            The file's text (what :meth:`to_json` wrote).
        name : str
            The file's name, for the messages.

        Returns
        -------
        spec : CampaignSpec
            The description, checked.

        Raises
        ------
        InputError
            Not JSON, not a jaxhinf campaign, fields missing or unexpected, or a field that
            fails :meth:`checked`; the message starts with ``name``.
        """
        try:
            d = json.loads(text)
        except json.JSONDecodeError as err:
            raise InputError(f"{name}: not JSON ({err})") from None
        if not isinstance(d, dict) or d.pop("format", None) != FORMAT:
            raise InputError(f"{name}: not a jaxhinf campaign (format {FORMAT!r} expected)")
        fields = {f.name for f in dataclasses.fields(cls)}
        if set(d) != fields:
            raise InputError(f"{name}: fields {token(sorted(set(d) ^ fields))} missing or unexpected")
        for k in ("excitation_channels", "record_channels", "bins"):
            if not isinstance(d[k], list):
                raise InputError(f"{name}: {k} must be a list")
            d[k] = tuple(d[k])
        if d["constraint"] == "power":  # written before the rename, the same measure
            d["constraint"] = "rms"
        try:
            return cls(**d).checked()
        except InputError as err:
            raise InputError(f"{name}: {err}") from None
