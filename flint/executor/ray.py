"""``executor=ray``: the tasks of a phase on a Ray cluster (``pip install 'flint[ray]'``).

Every node of the cluster runs the same FLINT and plugins, and sees the data and output
folders at the same paths (shared storage): a task's arguments are names and paths, its work
(configs as plain data) goes to the object store once per phase, and each worker process builds
the live objects from it once (:meth:`Work.setup`) and keeps them for the tasks it runs next.

A task whose worker dies (killed, out of memory, its node lost) is rerun, up to
``max_retries`` times; its files are written atomically, so a killed attempt leaves nothing a
later one or a reader would take. A task that fails on bad input is not rerun: it fails alone.
"""

from __future__ import annotations

import logging
import os
import pickle
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from hashlib import sha256
from typing import Any

from flint.core.errors import ConfigError
from flint.executor.base import (
    Executor,
    OnOutcome,
    Outcome,
    Task,
    Work,
    check_keys,
    run_task,
)
from flint.executor.progress import JobProgress
from flint.executor.timeline import mark

log = logging.getLogger(__name__)
mark("flint.executor.ray imported")

INSTALL = "pip install 'flint[ray]'"
POLL_S = 0.5
"""How often the progress line is refreshed while tasks run."""
PRELOAD_WAIT_S = 10.0
"""How long :meth:`RayExecutor.prepare` waits at most for the early preloads
(:func:`connect_early`, about 2.5 s of imports on a 2-core machine) to end before it hands out
the warm-ups (a worker busy preloading could otherwise take a task before its warm-up); a
cluster with no CPUs yet (its workers still joining) holds the driver no longer than this."""
IDLE_POLL_S = 5.0
"""How long the driver waits for a task to end when it shows no progress line (polling and
asking the cluster for its resources twice a second cost the driver about 0.5 % of a core)."""


@dataclass
class RayOptions:
    """``executor=ray``: the tasks on a Ray cluster (every node with FLINT installed and the
    data at the same paths)."""

    name: str = "ray"
    """The executor (local | ray)."""
    address: str = ""
    """The cluster: "" starts a Ray on this machine for the job; "auto" joins the one
    ``ray start`` runs here; "ray://host:10001" a remote one through Ray Client; "host:6379"
    its head directly."""
    num_cpus: float = 1.0
    """CPUs each task holds (torch in a task runs as many threads, at least one)."""
    memory_mb: int = 0
    """Memory each task reserves, in MiB (0: none; Ray then schedules by CPUs alone)."""
    max_retries: int = 3
    """Times a task is rerun when its worker dies (never for a task failing on bad input)."""
    max_in_flight: int = 0
    """Tasks handed to the cluster at once (0: all; the cluster queues what it cannot run)."""
    local_cpus: int = 0
    """CPUs of the Ray started when address is "" (0: all of this machine's)."""
    niceness: int = 0
    """Niceness of the workers of the Ray started when address is "" (Ray's own default, 15,
    lets every other process on the machine go first; 0 runs tasks at the local executor's
    priority). A cluster of ``ray start`` keeps its own: RAY_worker_niceness in its
    environment."""


def import_ray() -> Any:
    """The ``ray`` module, or a :class:`ConfigError` that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(f"executor=ray needs Ray, which is not installed: {INSTALL}") from exc
    return ray


class RayExecutor(Executor):
    """Submits every task of a phase to Ray and gathers the outcomes as they finish."""

    name = "ray"
    Options = RayOptions
    in_process = False

    def __init__(self, options: RayOptions | None = None, *, progress: bool = True) -> None:
        self.options = opts = options or RayOptions()
        self.progress = progress
        if opts.num_cpus <= 0 or opts.memory_mb < 0 or opts.max_retries < 0:
            raise ConfigError(
                "executor.num_cpus must be > 0, executor.memory_mb and executor.max_retries >= 0"
            )
        if opts.max_in_flight < 0 or opts.local_cpus < 0:
            raise ConfigError("executor.max_in_flight and executor.local_cpus must be >= 0")
        if not 0 <= opts.niceness <= 19:
            raise ConfigError(f"executor.niceness must be in 0..19, got {opts.niceness}")
        self.ray = import_ray()
        self._started = False
        self._shipped: tuple[str, Any] | None = None
        """The latest work's hash and its object-store reference (shipped once)."""
        self._warming: list[Any] = []
        """The warm-up tasks of :meth:`prepare` (kept referenced until the executor closes)."""
        self._preloads: list[Any] = []
        """The early connection's preload tasks (:func:`connect_early`), until :meth:`prepare`
        has waited for them."""

    # --- connection ----------------------------------------------------------------------

    def __enter__(self) -> RayExecutor:
        ray, opts = self.ray, self.options
        early = _take_early()
        if ray.is_initialized() and early is not None:
            if _same_cluster(early.options, opts):  # connected before the command's imports
                self._started = True
                self._preloads = early.preloads
                return self
            ray.shutdown()  # the composed config asks for another cluster than the arguments
            mark("driver: early connection dropped (another cluster)")
        if ray.is_initialized():
            return self
        if opts.address not in ("", "auto"):
            _check_reachable(opts.address)
        kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "include_dashboard": False}
        if opts.address:
            kwargs["address"] = opts.address
        else:
            kwargs["_system_config"] = {"worker_niceness": opts.niceness}
            if opts.local_cpus:
                kwargs["num_cpus"] = opts.local_cpus
        mark("driver: ray.init")
        try:
            ray.init(**kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise ConfigError(_connect_error(opts.address, exc)) from exc
        self._started = True
        mark("driver: ray connected")
        log.info("ray: %s CPUs in the cluster", ray.cluster_resources().get("CPU", 0))
        return self

    def preload(self) -> None:
        """Have a worker per task slot import FLINT, its plugins and torch now (a task of
        :func:`_preload`), while the driver still imports its own: a worker starts at the
        connect, but would import all that only with its first task."""
        slots = self._slots()
        self._preloads = [self._remote(_preload, retries=0).remote() for _ in range(slots)]
        mark(f"driver: {slots} preload task(s) submitted")

    def _slots(self, tasks: int = 0) -> int:
        """Tasks the cluster runs at once (at most ``tasks``, 0: no limit)."""
        slots = max(1, int(self.ray.cluster_resources().get("CPU", 0) // self.options.num_cpus))
        for limit in (tasks, self.options.max_in_flight):
            slots = min(slots, limit) if limit else slots
        return slots

    def close(self) -> None:
        self._warming.clear()
        self._preloads.clear()
        self._shipped = None
        if self._started:
            self.ray.shutdown()
            self._started = False

    # --- tasks ---------------------------------------------------------------------------

    def prepare(self, work: Work, *, tasks: int = 0) -> None:
        """Connect now, and have a worker per task slot of the cluster (at most ``tasks``, 0: no
        limit) import FLINT and build ``work``'s live objects while the driver builds its own:
        the first tasks then find them built. A warm-up that fails or dies changes nothing (the
        task that follows builds them itself, and fails or retries as it would have)."""
        if not self.ray.is_initialized():
            self.__enter__()
        key, work_ref = self._ship(work)
        if self._preloads:  # the warm-ups on workers free for them, before any task comes first
            wait = self._preloads
            self.ray.wait(wait, num_returns=len(wait), timeout=PRELOAD_WAIT_S)
            self._preloads = []
            mark("driver: preloads done")
        slots = self._slots(tasks)
        warm_up = self._remote(_warm_up, retries=0)
        self._warming = [warm_up.remote(key, work_ref, self._threads()) for _ in range(slots)]
        mark(f"driver: {slots} warm-up task(s) submitted")

    def map(
        self,
        work: Work,
        tasks: Sequence[Task],
        *,
        desc: str,
        state: Any = None,
        on_outcome: OnOutcome | None = None,
    ) -> dict[str, Outcome]:
        check_keys(tasks)
        if not tasks:
            return {}
        if not self.ray.is_initialized():
            self.__enter__()
        remote = self._remote(_run_on_worker)
        key, work_ref = self._ship(work)
        queue = list(tasks)
        pending: dict[Any, Task] = {}
        outcomes: dict[str, Outcome] = {}
        progress = JobProgress(desc, len(tasks), enabled=self.progress)
        limit = self.options.max_in_flight or len(tasks)
        try:
            while queue or pending:
                while queue and len(pending) < limit:
                    task = queue.pop(0)
                    pending[remote.remote(key, work_ref, task, self._threads())] = task
                    mark(f"driver: submitted {desc} {task.key}")
                timeout = POLL_S if self.progress else IDLE_POLL_S
                done, _ = self.ray.wait(list(pending), num_returns=1, timeout=timeout)
                for ref in done:
                    task = pending.pop(ref)
                    outcomes[task.key] = outcome = self._outcome(ref, task)
                    mark(f"driver: gathered {desc} {task.key}")
                    if on_outcome is not None:
                        on_outcome(outcome)  # the cluster goes on with the tasks in flight
                    progress.finished(outcome.ok, self._running(len(pending)))
                if not done:
                    progress.started(self._running(len(pending)))
        finally:
            for ref in pending:
                self.ray.cancel(ref)
            progress.close()
        return outcomes

    def _ship(self, work: Work) -> tuple[str, Any]:
        """``work``'s hash (what a worker keys its live objects by) and its reference in the
        object store, put there once for every phase and warm-up that shares it."""
        key = sha256(pickle.dumps(work)).hexdigest()[:16]
        if self._shipped is None or self._shipped[0] != key:
            self._shipped = (key, self.ray.put(work))
        return self._shipped

    def _remote(self, function: Any, retries: int | None = None) -> Any:
        opts = self.options
        resources: dict[str, Any] = {
            "num_cpus": opts.num_cpus,
            "max_retries": opts.max_retries if retries is None else retries,
            "retry_exceptions": False,
        }
        if opts.memory_mb:
            resources["memory"] = opts.memory_mb * 1024 * 1024
        return self.ray.remote(function).options(**resources)

    def _threads(self) -> int:
        return max(1, int(self.options.num_cpus))

    def _outcome(self, ref: Any, task: Task) -> Outcome:
        exceptions = self.ray.exceptions
        try:
            outcome: Outcome = self.ray.get(ref)
        except exceptions.RayTaskError:
            raise  # a bug in the task, raised here as it would be by the local executor
        except exceptions.RayError as exc:
            tries = self.options.max_retries + 1
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            return Outcome(
                task.key, error=f"{type(exc).__name__}: lost its worker {tries} times ({first})"
            )
        return outcome

    def _running(self, in_flight: int) -> int:
        """Tasks holding CPUs on the cluster now (at most those in flight; asked of the
        cluster only for a progress line that shows it)."""
        if not self.progress:
            return in_flight
        try:
            total = self.ray.cluster_resources().get("CPU", 0.0)
            free = self.ray.available_resources().get("CPU", 0.0)
        except (ConnectionError, RuntimeError):
            return in_flight
        return min(in_flight, round((total - free) / self.options.num_cpus))


_WORKER_STATE: dict[str, Any] = {}
"""This worker process's live objects for the phase it ran last (key: the work's hash).

Ray reuses a worker process for many tasks; building the backbone and strategies again for
each would cost more than labelling a short log, so the latest phase's are kept (one entry)."""


def _run_on_worker(key: str, work: Work, task: Task, threads: int) -> Outcome:
    """The remote function: one task on this worker's (cached) live objects."""
    mark(f"worker: task {task.key} starts (arguments unpickled)")
    setup = _live(key, work, task.key, threads)
    if not setup.ok:
        return setup
    outcome = run_task(work, setup.value, task)
    mark(f"worker: task {task.key} ends")
    return outcome


def _preload() -> bool:
    """The task of :meth:`RayExecutor.preload`: what any task of FLINT's needs imported."""
    mark("worker: preload starts")
    import torch  # noqa: F401

    from flint.core.registry import Registry

    Registry.load()
    mark("worker: preload done")
    return True


def _warm_up(key: str, work: Work, threads: int) -> bool:
    """The warm-up of :meth:`RayExecutor.prepare`: this worker's live objects for ``work``,
    built ahead of its first task (a remote function of its own name, so a worker busy
    warming up is never taken for one running a task)."""
    mark("worker: warm-up starts (arguments unpickled)")
    return _live(key, work, "warm-up", threads).ok


def _live(key: str, work: Work, name: str, threads: int) -> Outcome:
    """This worker's live objects for ``work`` (built once, then kept), or why they could not
    be built (bad input: the task named ``name`` fails with it)."""
    import torch

    torch.set_num_threads(threads)
    if key not in _WORKER_STATE:
        mark(f"worker: niceness {os.nice(0)}")
        _WORKER_STATE.clear()
        setup = run_task(_Setup(work), None, Task(name, None))
        if not setup.ok:
            return setup
        _WORKER_STATE[key] = setup.value
        mark("worker: setup done")
    return Outcome(name, _WORKER_STATE[key])


@dataclass
class _Setup(Work):
    """The setup of ``work`` as a task of its own, so bad input there fails like any task's."""

    work: Work

    def setup(self) -> Any:
        return None

    def run(self, state: Any, args: Any) -> Any:
        return self.work.setup()


@dataclass
class _EarlyConnection:
    """What :func:`connect_early` connected with, and the preload tasks it handed out."""

    options: RayOptions
    preloads: list[Any]


_early: _EarlyConnection | None = None
"""The command line's early connection, until a command's executor takes it over or
:func:`release_early` drops it."""
_CLUSTER_KEYS = ("address", "local_cpus", "niceness")
"""What of :class:`RayOptions` the connection itself depends on."""


def _take_early() -> _EarlyConnection | None:
    global _early
    early, _early = _early, None
    return early


def _same_cluster(a: RayOptions, b: RayOptions) -> bool:
    return all(getattr(a, k) == getattr(b, k) for k in _CLUSTER_KEYS)


def connect_early(args: Sequence[str]) -> bool:
    """Connect to the cluster that ``args`` (a command line's overrides) select with
    ``executor=ray`` and preload FLINT on its workers, before the command imports torch and
    its plugins (2-3 s): on a 2-core machine the workers' imports then run beside the driver's
    instead of after them. Only from overrides on the command line (``executor.*``, plain
    values); anything else, or anything that does not parse, connects later as before, and a
    composed config that asks for another cluster reconnects (:meth:`RayExecutor.__enter__`).
    Whether it connected."""
    if "executor=ray" not in args or {"-h", "--help"} & set(args):
        return False
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        return False  # the command's own connect says how to install it
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    dotlist = [a.removeprefix("executor.") for a in args if a.startswith("executor.")]
    try:
        node = OmegaConf.merge(OmegaConf.structured(RayOptions), OmegaConf.from_dotlist(dotlist))
        options = OmegaConf.to_object(node)
        assert isinstance(options, RayOptions)
        executor = RayExecutor(options, progress=False)
        if executor.ray.is_initialized():
            return False
        executor.__enter__()
    except (OmegaConfBaseException, ValueError, ConfigError) as exc:
        log.debug("no early connect: %s", exc)
        return False
    executor.preload()
    global _early
    _early = _EarlyConnection(options, executor._preloads)
    return True


def release_early() -> None:
    """Drop an early connection no command took over (its command failed before it ran)."""
    if _take_early() is not None:
        import ray

        ray.shutdown()


def _check_reachable(address: str) -> None:
    """Fail in seconds, not after Ray's minute of retries, when nothing listens there."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(
            f"executor.address={address}: expected auto, ray://host:port or host:port"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=5):
            pass
    except OSError as exc:
        raise ConfigError(
            f"executor.address={address}: no Ray cluster is reachable there ({exc}). Start one "
            "with `ray start --head` and pass its address, or executor.address='' to run a "
            "Ray on this machine"
        ) from exc


def _connect_error(address: str, exc: BaseException) -> str:
    what = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if "ray[client]" in what:
        return f"executor.address={address} goes through Ray Client, not installed: {INSTALL}"
    if address == "auto":
        return (
            f"executor.address=auto: no Ray cluster runs on this machine ({what}). Start one "
            "with `ray start --head`, or pass executor.address='' to run a Ray for this job"
        )
    return f"executor.address={address or '(local)'}: Ray did not start or connect: {what}"
