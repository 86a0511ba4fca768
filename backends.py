"""Where many independent jobs run: this process, local processes, or a Ray cluster.

:func:`imap_unordered` maps a picklable function over items and yields ``(item, result,
error)`` as each finishes, on one of :data:`BACKENDS`:

- ``serial``: here, in order;
- ``process``: ``workers`` local processes (``concurrent.futures``);
- ``ray``: tasks on a Ray cluster, ``ray.init(address=address)`` (``None``: start a local
  one; ``"auto"``: the running cluster), one CPU each. The function and items travel by
  pickle and the results come back to this process, so a cluster needs no shared folder
  for them.

A job that raises yields its error (``"Type: message"``) instead of a result, and the
rest go on. The leaderboard (``simgap bench``) and the diagnosis's case benchmarks
(``simgap sim2real check|independent``) run on it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: The backends :func:`imap_unordered` runs on.
BACKENDS = ("serial", "process", "ray")


def _describe(err: BaseException) -> str:
    """``Type: message`` of the job's own exception (a Ray task error's cause)."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, BaseException):
        err = cause
    return f"{type(err).__name__}: {err}"


def imap_unordered(fn: Callable[[T], R], items: Iterable[T], backend: str = "serial",
                   workers: int = 1, address: str | None = None
                   ) -> Iterator[tuple[T, R | None, str | None]]:
    """Yield ``(item, fn(item), None)``, or ``(item, None, error)``, as jobs finish.

    Raises:
        ValueError: for an unknown backend, ``workers < 1``, or ray not installed.

    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    todo = list(items)
    if backend == "serial" or (backend == "process" and workers == 1):
        for item in todo:
            try:
                yield item, fn(item), None
            except Exception as err:  # noqa: BLE001  (reported; the rest go on)
                yield item, None, _describe(err)
        return
    if backend == "process":
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(fn, item): item for item in todo}
            for fut in as_completed(futures):
                err = fut.exception()
                yield (futures[fut], None, _describe(err)) if err is not None else \
                    (futures[fut], fut.result(), None)
        return
    yield from _ray(fn, todo, address)


def _ray(fn: Callable[[T], R], todo: list[T], address: str | None
         ) -> Iterator[tuple[T, R | None, str | None]]:
    try:
        import ray
    except ModuleNotFoundError:
        raise ValueError("the ray backend needs ray: pip install 'simgap[dist]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs: dict[Any, T] = {remote.remote(item): item for item in todo}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            item = refs.pop(ready[0])
            try:
                yield item, ray.get(ready[0]), None
            except Exception as err:  # noqa: BLE001  (a job, or its worker, failed)
                yield item, None, _describe(err)
    finally:
        if started:
            ray.shutdown()
