"""Engines that run a sweep's configurations and hand back each record as it finishes.

Local processes are the default (``concurrent.futures`` with ``spawn`` workers, nothing to
install). With Ray (``pip install 'snake-console[cluster]'``) each run is one Ray task, with
its seed in its configuration: ``auto`` joins the local instance that ``ray start`` made, or
starts one (``workers`` CPUs), and an address joins that cluster. Either way results come back
as they finish (``as_completed``, ``ray.wait``), so the caller stores each one at once.

Both yield ``(cfg, record, failure)``: ``record`` is :func:`console.sweep.runner.execute`'s
result (which holds the run's own error, if any), or None with ``failure`` saying why the
engine lost the run (a worker process died, a Ray node went away). A lost run is not stored:
the next invocation runs it again.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from .runner import execute

Result = tuple[dict[str, Any], dict[str, Any] | None, str | None]


def run_local(todo: list[dict[str, Any]], workers: int) -> Iterator[Result]:
    """Run ``todo`` in ``workers`` local processes.

    Stopped early (Ctrl-C, SIGTERM through :func:`console.runtime.signals.sigterm_as_interrupt`,
    an error, the caller closing the stream) it ends its workers too: a run in flight is lost
    (the next invocation runs it again) instead of running on, unseen, to its end."""
    if not todo:
        return
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))), mp_context=ctx)
    finished = False
    try:
        futures = {pool.submit(execute, cfg): cfg for cfg in todo}
        for fut in as_completed(futures):
            cfg = futures[fut]
            try:
                yield cfg, fut.result(), None
            except Exception as exc:  # the worker died (killed, out of memory): not stored
                yield cfg, None, f"{type(exc).__name__}: {exc}"
        finished = True
    finally:
        # concurrent.futures has no public handle on its worker processes: its own
        # ``_processes`` (pid -> Process), read before shutdown() forgets them
        workers_alive = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        if not finished:
            for proc in workers_alive:
                if proc.is_alive():
                    proc.terminate()


def ray_available() -> bool:
    import importlib.util
    return importlib.util.find_spec("ray") is not None


def connect_ray(address: str, workers: int | None = None) -> bool:
    """Join (or start) Ray; True when this call started a local instance (shut it down after).

    ``auto``: the local instance ``ray start`` made if there is one, else a new one with
    ``workers`` CPUs; any other value is a cluster address (``HOST:6379`` or ``ray://…``).
    """
    if not ray_available():
        raise SystemExit("sweep --ray needs Ray: pip install 'snake-console[cluster]'")
    import ray

    if ray.is_initialized():
        return False
    if address != "auto":
        ray.init(address=address, log_to_driver=False)
        return False
    try:
        ray.init(address="auto", log_to_driver=False)
        return False
    except ConnectionError:
        pass
    for attempt in range(3):  # on a loaded machine the raylet can miss Ray's 30 s start window
        try:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            return True
        except Exception as exc:
            _end_ray_children()  # what the failed start left running
            if "timed out during startup" not in str(exc) or attempt == 2:
                raise
            ray.shutdown()
    return True


def _end_ray_children() -> None:
    """Terminate this process's own child processes that are Ray binaries (a failed
    ``ray.init`` leaves its GCS server behind; nothing else is touched)."""
    import os
    import signal
    from pathlib import Path

    import ray

    ray_dir = str(Path(ray.__file__).parent)
    me = str(os.getpid())
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            ppid = (proc / "stat").read_text().rsplit(")", 1)[1].split()[1]
            cmd = (proc / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
        except (OSError, IndexError):
            continue
        if ppid == me and cmd.startswith(ray_dir):
            try:
                os.kill(int(proc.name), signal.SIGTERM)
            except OSError:
                pass


def run_ray(todo: list[dict[str, Any]]) -> Iterator[Result]:
    """Run ``todo`` as Ray tasks (Ray already connected, :func:`connect_ray`)."""
    import ray

    task = ray.remote(num_cpus=1, max_retries=0)(execute)
    pending = {task.remote(cfg): cfg for cfg in todo}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                cfg = pending.pop(ref)
                try:
                    yield cfg, ray.get(ref), None
                except Exception as exc:  # a worker or node died: not stored
                    yield cfg, None, f"{type(exc).__name__}: {exc}"
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
