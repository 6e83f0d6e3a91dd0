"""Where a comparison's runs go: Dask distributed, or this process.

Dask (``distributed``) rather than Ray: it is a small pure-Python wheel, its ``LocalCluster`` runs
one single-threaded worker process per core (libsumo allows one simulation per process), and the
same ``Client`` connects to a scheduler on other machines (``dask scheduler`` and ``dask worker
ADDRESS`` on each) with no change — ``--address tcp://host:8786``. We write no scheduler, sockets
or pool of our own.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from signalsight.experiments.compare.tasks import Store, Task, run_task
from signalsight.experiments.interrupted import Interrupted

__all__ = ["Failure", "run_tasks"]

Progress = Callable[[int, int, Task], None]


@dataclass(frozen=True)
class Failure:
    """A run that failed: its scenario, controller, seed and the error."""

    scenario: str
    controller: str
    seed: int
    phase: str
    error: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_tasks(
    tasks: Sequence[Task],
    *,
    workers: int = 0,
    address: str | None = None,
    store: Store | None = None,
    progress: Progress | None = None,
) -> tuple[dict[str, dict[str, Any]], list[Failure]]:
    """Run ``tasks`` (stored ones are read back, not rerun); rows by task key, and failures.

    Args:
        workers: local worker processes (0: one per core); 1 with no ``address`` runs them here,
            one after another.
        address: a running Dask scheduler to send the runs to.

    Raises:
        ValueError: the scheduler at ``address`` cannot be reached.
    """
    unique = list({t.key(): t for t in tasks}.values())
    rows: dict[str, dict[str, Any]] = {}
    pending = []
    for t in unique:
        stored = store.get(t) if store is not None else None
        if stored is not None:
            rows[t.key()] = stored
        else:
            pending.append(t)
    done = len(rows)
    failures: list[Failure] = []

    def finish(task: Task, row: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        if "error" in row:
            failures.append(
                Failure(task.spec.name, task.controller, task.seed, task.phase, row["error"])
            )
        else:
            rows[task.key()] = row
            if store is not None:
                store.put(task, row)
        if progress is not None:
            progress(done, len(unique), task)

    if progress is not None and done:
        progress(done, len(unique), unique[0])
    if not pending:
        return rows, failures
    try:
        if address is None and workers == 1:
            for task in pending:
                finish(task, run_task(task))
            return rows, failures
        _run_dask(pending, workers, address, finish)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the finished runs are in the store
        kept = None if store is None else store.dir
        raise Interrupted(done, len(unique), kept) from None
    return rows, failures


def _run_dask(
    pending: Sequence[Task],
    workers: int,
    address: str | None,
    finish: Callable[[Task, dict[str, Any]], None],
) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise RuntimeError(
            f"Dask distributed is not importable ({exc}): pip install distributed"
        ) from exc
    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core"):
        logging.getLogger(name).setLevel(logging.WARNING)  # its INFO chatter is not progress
    cluster = None
    try:
        if address is None:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout="5s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        with client:
            futures = client.map(run_task, list(pending), pure=False)
            owner = {f.key: t for f, t in zip(futures, pending, strict=True)}
            for future in as_completed(futures):
                task = owner[future.key]
                try:
                    row = future.result()
                except Exception as exc:  # a worker that died with the run
                    row = {"error": f"{type(exc).__name__}: {exc}"}
                finish(task, row)
    finally:
        if cluster is not None:
            cluster.close()
