"""Run the parts of one kernel call on several threads, the first on the calling thread.

concurrent.futures.ThreadPoolExecutor, made afresh for each call, started the second part of a
500-robot round's beam kernel 0.1-3.8 ms after the first (measured on a 2-core machine): the
pool creates its threads as tasks are submitted, and the calling thread only waits. Here the
calling thread starts the helper threads, then runs part 0 itself; each part is a compiled
call that releases the GIL, so the parts overlap from their start. The helpers are joined
before this returns or raises (an interrupt on the calling thread included), so no part
still writes into the caller's arrays afterwards.
"""

from __future__ import annotations

import threading
from typing import Callable


def run_parts(fn: Callable[[int], None], n: int) -> None:
    """``fn(0)``, ``fn(1)``, ... ``fn(n - 1)``, on ``n`` threads at once (``fn(0)`` on this one).

    The first exception raised by a part, in part order, is re-raised once every part has ended.
    A part whose thread cannot be started (a limit on threads or processes) runs on this thread
    after the first: the parts write separate outputs, so the result is the same."""
    if n <= 1:
        if n == 1:
            fn(0)
        return
    errors: list = [None] * n

    def part(j: int) -> None:
        try:
            fn(j)
        except BaseException as exc:  # noqa: BLE001 - handed to the calling thread below
            errors[j] = exc

    helpers = [threading.Thread(target=part, args=(j,), name=f"bapp-part-{j}", daemon=True) for j in range(1, n)]
    here = [0]  # the parts this thread runs: the first, and any whose thread could not start
    try:
        for j, t in enumerate(helpers, start=1):
            try:
                t.start()
            except RuntimeError:  # "can't start new thread" (a process or thread limit): run it here
                here.append(j)
        for j in here:
            part(j)
    finally:
        _join(helpers)
    for exc in errors:
        if exc is not None:
            raise exc


def _join(threads) -> None:
    """Join every started thread; an interrupt that lands meanwhile waits for the last of them
    (each part is a few milliseconds of compiled work), then propagates."""
    pending: BaseException | None = None
    for t in threads:
        while t.ident is not None:
            try:
                t.join()
                break
            except BaseException as exc:  # noqa: BLE001 - KeyboardInterrupt, or what a handler raised
                pending = pending or exc
    if pending is not None:
        raise pending
