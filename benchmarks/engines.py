"""Execution engines: where the runs of a batch or a sweep are computed.

An engine maps a picklable, module-level function over a list of items and yields the
results as they complete (in any order: the caller keys every result, so the order never
decides a number). The numbers of a run depend only on the run itself (its seeds come from
its key, never from the worker), so every engine and every worker count gives the same rows.

Engines, chosen by :func:`parse_scheduler`:

- ``local`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` of ``jobs``
  processes on this machine (in-process when ``jobs == 1`` or there is one item);
- ``local:N``: a Dask ``LocalCluster`` of ``N`` worker processes started for the batch;
- ``tcp://HOST:PORT``: a running Dask cluster (``dask scheduler`` and ``dask worker`` on each
  machine, or dask-jobqueue on a batch system).
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, TypeVar

from plant.errors import InputError

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class EngineSpec:
    """Which engine, with how many workers.

    Attributes
    ----------
    kind : {"local", "dask-local", "dask"}
        The local process pool, a Dask ``LocalCluster`` started here, or a running cluster.
    workers : int
        Processes of the pool or of the ``LocalCluster``; for ``"dask"`` the cluster's own.
    address : str, optional
        Scheduler address of a running cluster (``tcp://HOST:PORT``).
    """

    kind: str = "local"
    workers: int = 1
    address: str | None = None


def parse_scheduler(scheduler: str | None, jobs: int | None = None) -> EngineSpec:
    """The engine of ``--scheduler`` (``None``, ``local:N`` or ``tcp://HOST:PORT``) and ``--jobs``.

    Raises
    ------
    plant.errors.InputError
        Naming the option and the value, for anything else.
    """
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise InputError(f"--jobs must be an integer >= 1, got {jobs!r}", key="jobs",
                         value=jobs)
    if scheduler is None or scheduler == "":
        return EngineSpec("local", jobs or os.cpu_count() or 1)
    if scheduler.startswith("local:"):
        n = scheduler.removeprefix("local:")
        if not n.isdigit() or int(n) < 1:
            raise InputError(f"--scheduler local:N needs a whole number N >= 1, got "
                             f"{scheduler!r}", key="scheduler", value=scheduler)
        return EngineSpec("dask-local", int(n))
    if scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        return EngineSpec("dask", 0, scheduler)
    raise InputError(f"--scheduler must be local:N or a scheduler address tcp://HOST:PORT, "
                     f"got {scheduler!r}", key="scheduler", value=scheduler)


class Engine(ABC):
    """Maps a function over items on some workers; a context manager that frees them."""

    spec: EngineSpec

    @abstractmethod
    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        """Yield ``fn(item)`` for every item, as each completes (any order)."""

    @abstractmethod
    def close(self) -> None:
        """Release the workers."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class LocalEngine(Engine):
    """A process pool on this machine (``jobs`` processes; in-process for one)."""

    def __init__(self, spec: EngineSpec) -> None:
        self.spec = spec

    def close(self) -> None:
        """Nothing to release: each :meth:`map_unordered` call owns its pool."""

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[R]:
        """Run ``fn`` over ``items`` in at most ``spec.workers`` processes."""
        items = list(items)
        workers = min(self.spec.workers, len(items))
        if workers <= 1:
            for item in items:
                yield fn(item)
            return
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(fn, item) for item in items]
            for fut in as_completed(futures):
                yield fut.result()


def open_engine(spec: EngineSpec) -> Engine:
    """The engine of ``spec`` (Dask engines import :mod:`distributed` only when asked for)."""
    if spec.kind == "local":
        return LocalEngine(spec)
    from benchmarks.dask_engine import DaskEngine

    return DaskEngine(spec)
