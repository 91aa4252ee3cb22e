"""Running work on a Ray cluster (the optional extra ``multifinger[ray]``): connecting, and plain Ray tasks.

Two jobs use it, both with plain Ray tasks (``ray.remote``, ``ray.wait``, ``ray.get``, :func:`run_tasks`):

* an evaluation's episodes (``multifinger evaluate … --ray ADDRESS``, :func:`agents.evaluation.evaluate`), in
  tasks of a few episodes that each build their episode runner once; the records are written in job order,
  so the files are those of a local run and an interrupted run resumes as usual;
* a sweep (``multifinger sweep``, :mod:`agents.sweep`): every (config file, seed) trained — and evaluated —
  as one Ray task.

Episodes and training runs are deterministic and depend on nothing that ran before them, which is why
where they run changes no result.  ``ADDRESS`` is ``local`` (start a Ray instance on this machine),
``auto`` (the cluster this machine is part of), ``ray://host:port`` (Ray Client) or ``host:port`` (a head
node's GCS).  Ray is imported only here and only when a Ray address is used.
"""

from __future__ import annotations

import contextlib
import re
import socket
from collections.abc import Iterator, Sequence

RAY_EXTRA = "--ray needs the optional extra: pip install 'multifinger[ray]'"
CONNECT_TIMEOUT_S = 10.0  # how long a Ray address may take to accept a connection
_START_ONE = "start a cluster with 'ray start --head' or use --ray local"
_HOST_PORT = re.compile(r"^(ray://)?[A-Za-z0-9_.\-\[\]:]+:(\d{1,5})$")


# ------------------------------------------------------------------ connecting
def import_ray():
    """The ``ray`` module; without the extra a ValueError says how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(RAY_EXTRA) from None
    return ray


def check_address(address: str) -> str:
    """``address`` if it is ``local``, ``auto``, ``ray://host:port`` or ``host:port``; else a ValueError."""
    if address in ("local", "auto"):
        return address
    m = _HOST_PORT.match(address)
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise ValueError(f"Ray address {address!r}: expected 'local', 'auto', 'ray://HOST:PORT' or 'HOST:PORT'")
    return address


@contextlib.contextmanager
def connect(address: str) -> Iterator[None]:
    """Connected to the Ray cluster at ``address`` while the block runs.

    ``local`` starts a Ray instance on this machine (with all its CPUs) and stops it afterwards; any other
    address connects to a running cluster and disconnects afterwards.  A process already connected to Ray
    (``ray.init`` called before) keeps its connection and uses it whatever ``address`` says.
    """
    ray = import_ray()
    if ray.is_initialized():
        yield
        return
    check_address(address)
    if address not in ("local", "auto"):
        _check_reachable(address)  # Ray itself would retry an address where nothing listens for minutes
    try:
        if address == "local":
            ray.init(address="local", include_dashboard=False, logging_level="WARNING")
        else:
            ray.init(address=address, logging_level="WARNING")
    except ConnectionError as exc:
        raise ValueError(f"Ray address {address!r}: no Ray cluster answered ({' '.join(str(exc).split())}); "
                         f"{_START_ONE}") from None
    try:
        yield
    finally:
        ray.shutdown()


def _check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A ValueError unless something accepts a TCP connection at ``address``'s host and port."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ValueError(f"Ray address {address!r}: nothing answers there ({exc.strerror or exc}); {_START_ONE}") from None


def cluster_cpus() -> int:
    """The CPUs of the connected Ray cluster (the tasks that can run at once)."""
    return int(import_ray().cluster_resources().get("CPU", 0))


def _remote(function, **options):
    """``function`` as a Ray task asking for one CPU (plus ``options`` of ``ray.remote``)."""
    return import_ray().remote(num_cpus=1, **options)(function)


def _as_completed(refs: Sequence) -> Iterator:
    """The object references ``refs`` in the order their tasks finish."""
    ray = import_ray()
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield from done


def run_tasks(function, calls: Sequence[tuple], max_calls: int = 0) -> Iterator[tuple[int, object]]:
    """``(index in calls, result)`` of ``function(*call)`` for every call, each run as a Ray task (one CPU) on the
    connected cluster, in the order the tasks finish.  ``max_calls`` > 0: a worker process runs at most that
    many tasks before Ray replaces it (``max_calls=1``: a fresh process per task)."""
    ray = import_ray()
    options = {"max_calls": max_calls} if max_calls else {}
    task = _remote(function, **options)
    index = {task.remote(*call): i for i, call in enumerate(calls)}
    for ref in _as_completed(list(index)):
        yield index[ref], ray.get(ref)
