"""``jaxhinf campaign systems`` and ``simulate``, and the reference norm of ``report``: the
systems of a campaign (the built-in plants, saved ones, the Procedure 4 controller and model).
"""

from __future__ import annotations

import functools
from pathlib import Path

from .._errors import InputError

PLANTS = ("avis", "two_mass")

#: what Procedure 4 of a campaign estimates, named apart from the weighted Delta_o of
#: ``jaxhinf avis`` (the dual-Youla set with the loop-shaping weights W, V of Sec. II-C)
UNWEIGHTED = "the unweighted Delta_o (29): dual-Youla set of (P^, C) with W = V = I"


def simulate(args) -> int:
    """``campaign simulate``: the software rig answers the excitation waited for."""
    from .._campaign import Campaign, CampaignRig, load_system

    c = Campaign(args.dir)
    if args.drop < 0:
        raise InputError(f"--drop must be >= 0, got {args.drop}")
    plant = load_plant(args.plant)
    if plant.shape != (c.spec.n_outputs, c.spec.n_inputs):
        raise InputError(f"--plant {args.plant} is {plant.shape[0]}x{plant.shape[1]}, the "
                         f"campaign {c.spec.n_outputs}x{c.spec.n_inputs} (outputs x inputs)")  # fmt: skip
    controller = load_system(c.directory.file("controller.npz")) if c.spec.procedure == 4 else None
    rig = CampaignRig(plant, noise_std=args.noise, seed=args.seed, clip=args.clip, drop=args.drop,
                      controller=controller)  # fmt: skip
    seq = c.waiting()
    if seq is None:
        raise InputError(f"{args.dir}: the campaign has finished; nothing to answer")
    exc = c.directory.excitation(seq, c.spec.file_format)
    if not exc.is_file():
        raise InputError(f"{exc}: no excitation for experiment {seq}; run 'jaxhinf campaign next' first")
    rec = c.directory.record(seq, c.spec.file_format)
    rig.answer(exc, rec)
    print(f"experiment {seq}: the simulated rig wrote {rec}")
    return 0


def load_plant(name: str, dt=None):
    """``--plant``: a built-in plant by name, or a saved system."""
    from .._campaign import load_system

    return _builtin_plant(name) if name in PLANTS else load_system(name, dt=dt)


@functools.cache
def _builtin_plant(name: str):
    """The AVIS model takes seconds to build: once per process (a StateSpace is immutable)."""
    from .. import plants

    return plants.avis(output="zphi") if name == "avis" else plants.two_mass()


def systems(args) -> int:
    """Check and write the systems of a Procedure 4 campaign (nothing is written on a refusal)."""
    from .. import plants, robust
    from .._campaign import load_system, save_system
    from .._errors import UnstableSystemError
    from .._hinf import hinf_norm

    if (args.model is None) == (args.order is None):
        raise InputError("give --model FILE, or --order K for P^ = the balanced truncation of "
                         "--plant")  # fmt: skip
    if args.order is not None and args.plant is None:
        raise InputError("--order K reduces --plant: give --plant NAME|FILE")
    if args.controller is None and args.plant != "avis":
        raise InputError("--controller FILE is needed (only --plant avis has a built-in one)")
    plant = load_plant(args.plant, args.dt) if args.plant else None
    C = (load_system(args.controller, dt=args.dt) if args.controller
         else plants.avis_controller("zphi"))  # fmt: skip
    if args.order is not None:
        P_hat = robust.balanced_truncation(plant, args.order)
        model = f"balanced truncation of --plant {args.plant} to {P_hat.n_states} states"
    else:
        P_hat = load_system(args.model, dt=args.dt)
        model = f"--model {args.model}"
    p, q = P_hat.shape
    named = [("--controller", C, (q, p))] + ([("--plant", plant, (p, q))] if plant else [])
    for what, sys_, shape in named:
        if sys_.shape != shape:
            raise InputError(f"{what} is {sys_.shape[0]}x{sys_.shape[1]}, but the model P^ is "
                             f"{p}x{q}: need {shape[0]}x{shape[1]}")  # fmt: skip
        if abs(sys_.dt - P_hat.dt) > 1e-9 * P_hat.dt:
            raise InputError(f"{what}: sample time {sys_.dt:g} s, the model's {P_hat.dt:g} s")
    try:
        model_set = robust.dual_youla(P_hat, C)
        delta = model_set.delta_from_plant(plant) if plant is not None else None
    except UnstableSystemError as err:
        raise InputError(f"Procedure 4 needs a controller that stabilizes the model and the "
                         f"plant: {err}") from None  # fmt: skip
    truth = hinf_norm(delta) if delta is not None else None
    out = Path(args.outdir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: not a directory")
    out.mkdir(parents=True, exist_ok=True)
    files = [("controller.npz", C), ("model.npz", P_hat)] + ([("plant.npz", plant)] if plant else [])
    for name, sys_ in files:
        save_system(out / name, sys_)
    print(f"wrote {', '.join(str(out / n) for n, _ in files)}")
    print(f"  controller C: {C.n_states} states; model P^: {model}; {p} output(s), {q} input(s), "
          f"dt = {P_hat.dt:g} s")
    if truth is not None:
        print(f"  ||Delta_o||_inf = {float(truth.gamma):.6g} at {float(truth.frequency_hz):.4g} Hz "
              f"(SLICOT AB13DD), {UNWEIGHTED}")
    print(f"  next: jaxhinf campaign init DIR --procedure 4 --inputs {q} --outputs {p} --samples N "
          f"--dt {P_hat.dt:g} --controller {out / 'controller.npz'} --model {out / 'model.npz'}")
    return 0


def reference(c, name: str) -> dict:
    """``report --reference-plant``: the norm of what the campaign estimates, from a model of
    the true plant (Procedure 4: the unweighted Delta_o of that plant, (29))."""
    from .. import robust
    from .._campaign import load_system
    from .._hinf import METHOD_WORDS, finite_time_norm, hinf_norm

    spec = c.spec
    plant = load_plant(name)
    if plant.shape != (spec.n_outputs, spec.n_inputs):
        raise InputError(f"--reference-plant {name} is {plant.shape[0]}x{plant.shape[1]}, the "
                         f"campaign {spec.n_outputs}x{spec.n_inputs} (outputs x inputs)")  # fmt: skip
    if abs(plant.dt - spec.dt) > 1e-6 * spec.dt:
        raise InputError(f"--reference-plant {name}: sample time {plant.dt:g} s, the campaign's "
                         f"{spec.dt:g} s")  # fmt: skip
    if spec.procedure == 4:
        C = load_system(c.directory.file("controller.npz"))
        P_hat = load_system(c.directory.file("model.npz"))
        system = robust.dual_youla(P_hat, C).delta_from_plant(plant)
        what = UNWEIGHTED
    else:
        system, what = plant, "the plant (excitation to record)"
    truth = hinf_norm(system)
    ftn = finite_time_norm(system, spec.N)
    return {"system": what, "plant": name, "hinf_norm": float(truth.gamma),
            "frequency_hz": float(truth.frequency_hz), "method": METHOD_WORDS[truth.method],
            "finite_time_norm": ftn, "N": spec.N}  # fmt: skip
