"""Ctrl-C and SIGTERM for ``bapp-run``: one exception, one way to defer them, one exit policy.

Standard library only, so the console script can use it before anything heavy is imported.

* SIGINT raises :class:`KeyboardInterrupt` (Python's default) and SIGTERM raises
  :class:`Terminated`, a KeyboardInterrupt, once :func:`terminate_raises` is installed: a batch
  scheduler's stop is handled exactly like Ctrl-C.
* :class:`Deferred` holds both signals back while something must not be cut in half (a part
  file written and booked, Hydra composing a config); the first one that arrived is delivered
  when the hold ends, to whatever handler is installed then.
* :func:`stay_deaf` ignores both for the rest of the process: once the program is on its way
  out, a second Ctrl-C must not turn a clean exit into a traceback.
* :func:`exit_code` is the exit status of an interrupted command: 128 + the signal number
  (130 for Ctrl-C, 143 for SIGTERM), as a shell reports a process killed by that signal.
* :func:`arrivals` counts the signals the handlers of :func:`terminate_raises` have seen, and
  :func:`behind` finds the interrupt behind another exception. A signal that lands while a
  compiled (numba) kernel runs is raised when the kernel returns, and CPython then reports
  it as ``SystemError: ... returned a result with an exception set`` with the
  KeyboardInterrupt as its cause: without these, such an interrupt looked like a failed
  trial, and the run went on.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import Iterator, Optional

SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: exit statuses of bapp-run
OK = 0  # every trial done
FAILED = 1  # some trial failed, or an internal error
BAD_INPUT = 2  # a bad config value, or results_dir not writable


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that the same clean-up runs."""

    signum = signal.SIGTERM


def exit_code(exc: BaseException) -> int:
    """128 + the signal behind an interrupt (SIGINT for a plain KeyboardInterrupt)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


_ARRIVED = [0, signal.SIGINT]  # signals seen by the raising handlers; the last one's number


#: a frame of this package is Python that LLVM calls back from native code (llvmlite's binding:
#: numba's object-cache callbacks); an exception raised there is dropped by ctypes ("Exception
#: ignored on calling ctypes callback function") and LLVM then reads a buffer that was never
#: filled: a make test run saw bapp-run die with SIGSEGV from a Ctrl-C that landed there
_NATIVE_CALLBACKS = f"{os.sep}llvmlite{os.sep}binding{os.sep}"
#: the standard library's weak containers, whose clean-up callbacks run when a key or value dies
#: (concurrent.futures keeps its threads in a WeakKeyDictionary and removes each from it in
#: such a callback, often on the main thread: the planning threads used one per round until
#: bapp._split, the process pool's own thread still does; threading keeps its threads in a
#: WeakSet too)
_WEAK_CALLBACKS = {f"{os.sep}weakref.py": ("remove", "_remove", "__call__"), f"{os.sep}_weakrefset.py": ("_remove",)}


def _in_finalizer(frame) -> bool:
    """Whether ``frame`` runs inside an object's ``__del__``, a weak container's clean-up
    callback, or a callback that native code made into llvmlite's binding (at any depth):
    where a raised exception is dropped."""
    while frame is not None:
        code = frame.f_code
        if code.co_name == "__del__" or _NATIVE_CALLBACKS in code.co_filename:
            return True
        for tail, names in _WEAK_CALLBACKS.items():
            if code.co_filename.endswith(tail) and code.co_name in names:
                return True
        frame = frame.f_back
    return False


def _redeliver_later(signum: int) -> None:
    """Send ``signum`` to this process again in 10 ms, from a helper thread."""
    timer = threading.Timer(0.01, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _raise(exc_type, signum, frame):
    _ARRIVED[0] += 1
    _ARRIVED[1] = signum
    if _in_finalizer(frame):
        # Python prints and drops an exception raised in __del__ or a weakref callback
        # ("Exception ignored in ..."): a signal landing while a finalizer runs (numba's LLVM
        # objects are disposed in one; a thread pool's threads leave a WeakKeyDictionary in one) would
        # leave a traceback on stderr and only the count above; in an LLVM callback it crashes
        # the process. Send it again once the finalizer or callback has returned (a few
        # bytecodes later), where it is raised as usual.
        _redeliver_later(signum)
        return
    raise exc_type()


def _raise_terminated(signum, frame):
    _raise(Terminated, signum, frame)


def _raise_interrupt(signum, frame):
    _raise(KeyboardInterrupt, signum, frame)


def arrivals() -> int:
    """How many SIGINT/SIGTERM the handlers of :func:`terminate_raises` have raised so far.
    A caller compares two readings: a change means an interrupt arrived in between, even when
    the code in between caught (or a compiled kernel garbled) the exception it raised."""
    return _ARRIVED[0]


def interrupt(signum: Optional[int] = None) -> KeyboardInterrupt:
    """The exception of the last signal seen (or of ``signum``): Terminated or KeyboardInterrupt."""
    signum = _ARRIVED[1] if signum is None else signum
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def behind(exc: BaseException, since: Optional[int] = None) -> Optional[KeyboardInterrupt]:
    """The interrupt behind ``exc``: a KeyboardInterrupt in its chain of causes and contexts
    (a signal raised inside a numba kernel comes back as a SystemError caused by it), or,
    when ``since`` (an earlier :func:`arrivals`) is given and a signal arrived after it, that
    signal's exception. None when ``exc`` is a plain error."""
    seen: set[int] = set()
    e: Optional[BaseException] = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    if since is not None and arrivals() != since:
        return interrupt()
    return None


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def terminate_raises() -> dict:
    """Make SIGTERM raise :class:`Terminated`, and SIGINT raise KeyboardInterrupt as before,
    both counted (:func:`arrivals`); return the handlers replaced (for :func:`restore`). An
    ignored SIGINT (a job started in the background) stays ignored. A no-op outside the main
    thread, where handlers cannot be set."""
    if not _main_thread():
        return {}
    old = {signal.SIGINT: signal.getsignal(signal.SIGINT),
           signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_terminated)}
    if old[signal.SIGINT] is signal.default_int_handler:
        signal.signal(signal.SIGINT, _raise_interrupt)
    return old


def restore(handlers: dict) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def stay_deaf() -> None:
    """Ignore SIGINT and SIGTERM until the process ends. An ignored signal stays ignored
    through interpreter shut-down (a Python handler does not), and across exec."""
    if _main_thread():
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


class Deferred:
    """Hold SIGINT and SIGTERM back; deliver the first that arrived when the hold ends.

    Use it as a context manager around a block, or call :meth:`hold` and :meth:`release`
    when the held stretch spans functions (the CLI holds while Hydra composes a job and
    releases at the start of its run). Holds nest: an inner hold hands its signal to the
    outer one. A no-op outside the main thread.
    """

    def __init__(self) -> None:
        self._previous: Optional[dict] = None
        self._caught: Optional[int] = None

    @property
    def holding(self) -> bool:
        return self._previous is not None

    def hold(self) -> None:
        if self._previous is not None or not _main_thread():
            return

        def note(signum, frame):
            if self._caught is None:
                self._caught = signum

        previous = {}
        try:
            for sig in SIGNALS:
                previous[sig] = signal.signal(sig, note)
        except (ValueError, OSError):  # an embedding interpreter without signal support
            pass
        self._previous = previous

    def release(self) -> None:
        """Put the previous handlers back and deliver a signal that arrived meanwhile."""
        previous, self._previous = self._previous, None
        if previous is None:
            return
        restore(previous)
        caught, self._caught = self._caught, None
        if caught is not None:
            signal.raise_signal(caught)

    def drop(self) -> None:
        """Put the previous handlers back and forget a held signal (the caller is ending anyway)."""
        previous, self._previous, self._caught = self._previous, None, None
        if previous is not None:
            restore(previous)

    def __enter__(self) -> "Deferred":
        self.hold()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored for the block. Worker processes started inside inherit the ignored
    disposition across exec, so they are deaf to Ctrl-C from birth (the parent stops them);
    a Ctrl-C pressed during the block itself (milliseconds of process start-up) is lost."""
    if not _main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
