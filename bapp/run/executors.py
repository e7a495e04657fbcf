"""Where the trials of one config run, beyond the local process pool (``runner=ray``).

:func:`bapp.run.runner.run` drives any object with the ``submit(fn, *args) -> Future`` and
``shutdown(wait, cancel_futures)`` methods of :class:`concurrent.futures.Executor`, so the
progress bar, chunked writes, failure reporting and resume are the same code for every
executor. :class:`RayExecutor` is that object for Ray: each trial is one Ray task (one CPU),
whose ``ObjectRef.future()`` is a standard ``Future``. A trial is determined by (config, seed,
trial index) alone, so the rows are the same as the local pool's, whichever node ran it.

Ray is an optional dependency (``pip install 'bapp[ray]'``); nothing here imports it before a
``RayExecutor`` is made.
"""

from __future__ import annotations

import importlib.util
import logging
import multiprocessing
import os
import sys
import threading
from concurrent.futures import Future
from typing import Any, Callable, Optional

from bapp.model.config import ConfigError

EXECUTORS = ("local", "ray")
RAY_MISSING = "runner=ray: Ray is not installed here; pip install 'bapp[ray]'"


def ray_installed() -> bool:
    try:
        return importlib.util.find_spec("ray") is not None
    except (ImportError, ValueError):  # ValueError: sys.modules["ray"] is None (blocked)
        return False


def check_executor(name: str) -> None:
    """Raise ConfigError naming the key, the value and what is allowed (or how to install it)."""
    if name not in EXECUTORS:
        raise ConfigError(f"runner.executor={name!r}: must be one of {', '.join(EXECUTORS)} "
                          "(runner=ray selects ray)")
    if name == "ray" and not ray_installed():
        raise ConfigError(RAY_MISSING)


def restore_start_method(start_method: str) -> None:
    """Make the global multiprocessing start method a standard one before a pool is made.

    Inside a joblib/loky worker (``hydra/launcher=joblib``) the global start method is
    ``"loky"``; a spawned child copies it from its parent's preparation data and dies on
    start-up ("cannot find context for 'loky'"), so every trial of the job failed with
    "worker process died". Outside such a worker this does nothing.
    """
    current = multiprocessing.get_start_method(allow_none=True)
    if current is not None and current not in multiprocessing.get_all_start_methods():
        multiprocessing.set_start_method(start_method, force=True)


class RayExecutor:
    """Trials as Ray tasks, behind the ``submit``/``shutdown`` of ``concurrent.futures``.

    Parameters
    ----------
    address : None starts a local Ray runtime with ``workers`` CPUs; otherwise the address of a
        running cluster (``"auto"`` on a cluster node, ``"ray://head:10001"`` through Ray
        Client), whose own CPUs then set how many trials run at once; its workers must be
        able to import bapp and ``runner.trial_fn`` (install bapp on every node). A local
        runtime's workers get this process's ``sys.path`` as ``PYTHONPATH``.
    workers : CPUs of the local runtime (one trial per CPU).
    env : environment variables of the Ray workers (the runner pins BLAS/numba threads to 1).

    A Ray runtime already initialised in this process (``ray.init`` by the caller) is used as
    it is and left running; one started here is shut down by :meth:`shutdown`.
    """

    def __init__(self, address: Optional[str], workers: int, env: Optional[dict[str, str]] = None):
        if not ray_installed():
            raise ConfigError(RAY_MISSING)
        import ray

        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = dict(include_dashboard=False, logging_level=logging.WARNING,
                                          runtime_env={"env_vars": dict(env or {})})
            if address is None and os.environ.get("RAY_ADDRESS"):
                address = os.environ["RAY_ADDRESS"]  # ray.init() would join that cluster anyway
            if address is None:
                kwargs["num_cpus"] = workers
                # like the spawned children of the local pool, the workers of a local runtime
                # import from this process's sys.path (a trial_fn outside the installed packages)
                paths = [p for p in sys.path if p and os.path.isdir(p)]
                kwargs["runtime_env"]["env_vars"].setdefault("PYTHONPATH", os.pathsep.join(dict.fromkeys(paths)))
            else:
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except (ConnectionError, ValueError) as exc:
                raise ConfigError(f"runner.ray_address={address!r}: cannot connect to a Ray cluster "
                                  f"({exc}); allowed: null (a local runtime), auto, or ray://host:port") from None
            self._started = True
        self._remote: dict[Callable, Any] = {}
        self._pending: dict[Any, Future] = {}
        self._lock = threading.Lock()

    def submit(self, fn: Callable, *args: Any) -> Future:
        """Run ``fn(*args)`` as a one-CPU Ray task; a standard Future of its return value."""
        remote = self._remote.get(fn)
        if remote is None:
            # a worker that dies (node lost, OOM kill) is retried once: trials are deterministic
            remote = self._remote[fn] = self._ray.remote(num_cpus=1, max_retries=1)(fn)
        ref = remote.remote(*args)
        fut = ref.future()
        with self._lock:
            self._pending[ref] = fut
        fut.add_done_callback(lambda _f, ref=ref: self._forget(ref))
        return fut

    def _forget(self, ref) -> None:
        with self._lock:
            self._pending.pop(ref, None)

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        """Cancel the trials not finished (``cancel_futures``); stop a runtime started here."""
        if cancel_futures:
            with self._lock:
                refs = list(self._pending)
            for ref in refs:
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - already finished or the runtime is gone
                    pass
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False
