"""One Monte Carlo study over several processes and hosts: ``jax.distributed`` set up for it.

``jaxhinf montecarlo CONFIG --distributed`` (a SLURM or Open MPI job) or ``--coordinator
HOST:PORT --num-processes K --process-id I`` (any launcher) calls :func:`initialize` before
anything touches a device; :func:`jaxhinf.montecarlo.run` then shards the study over the devices
of every process. A process that dies is detected by the heartbeats of JAX's coordination
service, which ends every other process of the job with a non-zero status; rerunning the same
commands resumes from the checkpoint.
"""

from __future__ import annotations

import os
import re
import sys

from .._errors import InputError

#: seconds without a heartbeat after which a process counts as dead and the job is ended
DEFAULT_TIMEOUT = 60
#: exit status of a process that left its job because another process of it was lost
LOST = 3
#: seconds every process waits for all the others to connect (jobs start unevenly)
CONNECT_TIMEOUT = 300

_HOST_PORT = re.compile(
    r"^(?:\[(?P<v6>[0-9A-Fa-f:.]+)\]|(?P<host>[A-Za-z0-9_.\-]+)):(?P<port>\d+)$"
)


def parse_host_port(text: str, option: str = "--coordinator") -> tuple[str, int]:
    """``HOST:PORT`` (``[IPv6]:PORT`` for an IPv6 address) -> ``(host, port)``.

    Parameters
    ----------
    text : the address, e.g. ``"node017:12345"`` or ``"[::1]:12345"``.
    option : the name given in the error message.

    Raises
    ------
    InputError
        Not ``HOST:PORT`` with a port in ``1..65535``.

    Examples
    --------
    >>> from jaxhinf.montecarlo._distributed import parse_host_port
    >>> parse_host_port("node017:12345")
    ('node017', 12345)
    """
    m = _HOST_PORT.match(text.strip()) if isinstance(text, str) else None
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise InputError(
            f"{option} must be HOST:PORT (the address of process 0 and a free port in "
            f"1..65535, e.g. node017:12345), got {text!r}"
        )
    return (m["host"] or f"[{m['v6']}]"), int(m["port"])


def _check_int(value, option: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise InputError(f"{option} must be an integer >= {low}, got {value!r}")
    return value


def initialize(
    *,
    distributed: bool = False,
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    timeout: float | None = None,
) -> bool:
    """Join a multi-process Monte Carlo job: ``jax.distributed.initialize`` with checked options.

    Call it before any JAX computation (before :func:`jaxhinf.montecarlo.run` or anything that
    asks for ``jax.devices()``); ``jaxhinf montecarlo`` does so for ``--distributed`` or
    ``--coordinator``.

    Parameters
    ----------
    distributed : bool, optional
        Let JAX detect the job (SLURM ``srun``, Open MPI ``mpirun``: the coordinator, the
        number of processes and this process's id come from the environment). Default False.
    coordinator, num_processes, process_id : str, int, int, optional
        An explicit job, all three or none: ``HOST:PORT`` of process 0 (which starts the
        coordination service there; every process gives the same address), the number of
        processes ``K`` and this process's id in ``0..K-1``. They take precedence over cluster
        detection.
    timeout : float, optional
        Seconds after which a process that sent no heartbeat counts as dead (default
        :data:`DEFAULT_TIMEOUT`, 60 s). The coordination service then ends every process of the
        job: a survivor exits with a non-zero status (JAX aborts it) within about twice this
        time, instead of waiting forever in a collective for a dead peer. Connecting waits up to
        ``max(timeout, 300)`` s for every process to start.

    Returns
    -------
    initialized : bool
        ``True`` when the distributed system was initialized here, ``False`` when nothing was
        asked (neither ``distributed`` nor an explicit job): a single process.

    Raises
    ------
    InputError
        An option is missing (one of the three explicit ones without the others) or has a bad
        value; the message names the option.
    ConnectionError
        The processes did not all connect within the connect timeout.
    RuntimeError
        Called after JAX already chose its devices or initialized the distributed system.

    Notes
    -----
    Every process runs the same steps of the study and receives all results. Only process 0
    writes: the checkpoint chunks and manifest (it holds the checkpoint directory's lock for
    the whole run), and, on the command line, the summary and ``--out``. All processes must
    therefore see the same checkpoint directory on a shared file system; on resume every
    process reads the manifest and the completed chunks from it and computes only the missing
    realizations. For the same keys and ``batch_size`` the results are bitwise those of one
    process, for any number of processes and after any number of lost hosts and reruns.

    Examples
    --------
    >>> from jaxhinf.montecarlo._distributed import initialize
    >>> initialize()  # nothing asked: a single process, nothing initialized
    False
    >>> initialize(coordinator="127.0.0.1:12345", num_processes=2)
    Traceback (most recent call last):
    ...
    jaxhinf._errors.InputError: --process-id is missing: --coordinator, --num-processes and --process-id go together
    """
    explicit = {
        "--coordinator": coordinator,
        "--num-processes": num_processes,
        "--process-id": process_id,
    }
    given = [k for k, v in explicit.items() if v is not None]
    if given and len(given) < 3:
        missing = next(k for k, v in explicit.items() if v is None)
        raise InputError(
            f"{missing} is missing: --coordinator, --num-processes and --process-id go together"
        )
    if timeout is None:
        timeout = DEFAULT_TIMEOUT
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout >= 1:
        raise InputError(f"--timeout must be a number of seconds >= 1, got {timeout!r}")
    kwargs = {}
    if given:
        parse_host_port(coordinator)
        num_processes = _check_int(num_processes, "--num-processes", 1)
        process_id = _check_int(process_id, "--process-id", 0)
        if process_id >= num_processes:
            raise InputError(
                f"--process-id must be in 0..{num_processes - 1} (--num-processes is "
                f"{num_processes}), got {process_id}"
            )
        kwargs = {"coordinator_address": coordinator.strip(), "num_processes": num_processes,
                  "process_id": process_id}  # fmt: skip
    elif not distributed:
        return False

    import jax
    from jax._src import xla_bridge

    if jax.distributed.is_initialized():
        raise RuntimeError("jax.distributed is already initialized in this process")
    if xla_bridge.backends_are_initialized():
        raise RuntimeError(
            "the distributed job must be joined before JAX chooses its devices: call "
            "jaxhinf.montecarlo._distributed.initialize before any JAX computation"
        )
    seconds = max(1, round(timeout))
    try:
        jax.distributed.initialize(
            **kwargs,
            initialization_timeout=max(seconds, CONNECT_TIMEOUT),
            heartbeat_timeout_seconds=seconds,
            # a finished process waits this long at exit for the others to finish too (they
            # run the same steps: seconds apart); longer only delays the end of a broken job
            shutdown_timeout_seconds=seconds,
        )
    except ValueError as err:  # cluster detection found no job
        raise InputError(
            f"--distributed found no SLURM or Open MPI job to join ({err}); start the "
            "processes with srun or mpirun, or give --coordinator HOST:PORT --num-processes K "
            "--process-id I"
        ) from None
    except RuntimeError as err:
        if "DEADLINE_EXCEEDED" in str(err) or "UNAVAILABLE" in str(err):
            where = kwargs.get("coordinator_address", "the coordinator")
            raise ConnectionError(
                f"could not join the distributed job at {where} within "
                f"{max(seconds, CONNECT_TIMEOUT)} s: {' '.join(str(err).split())[:300]}"
            ) from None
        raise
    return True


def leave_job(err: BaseException, prog: str = "jaxhinf montecarlo") -> None:
    """End this process of a distributed job at once after ``err``, with one line on stderr.

    A process that raised leaves without the exit barrier of ``jax.distributed`` (which would
    wait for the others, and they may wait for it in a collective): the others then fail in
    their next exchange with it, or are ended by the coordination service after the timeout.
    The status is 2 for a user mistake (:class:`jaxhinf.InputError`, ``OSError``; the others
    usually report the same), :data:`LOST` (3) when a collective failed because another process
    was lost. Any other exception is re-raised (the command line reports it as an internal
    failure).

    Parameters
    ----------
    err : the exception raised by the study in this process.
    prog : the command named in the message.
    """
    import jax

    where = f"process {jax.process_index()} of {jax.process_count()}"
    text = " ".join(str(err).split())
    if isinstance(err, (InputError, OSError)):
        if isinstance(err, OSError) and err.filename is not None:
            text = f"{err.filename}: {err.strerror or err}"
        status, line = 2, f"{prog}: error: {text} ({where})"
    elif isinstance(err, jax.errors.JaxRuntimeError):
        status = LOST
        line = (
            f"{prog}: error: {where} lost the job: another process failed or was lost "
            f"({text[:300]}); the checkpoint keeps every completed chunk: run the same "
            "commands again to resume"
        )
    else:
        raise err
    sys.stdout.flush()
    print(line, file=sys.stderr, flush=True)
    os._exit(status)
