"""The ``bapp-run`` console script: :func:`bapp.cli.main`, with Ctrl-C safe from the first
instant to the last.

Importing :mod:`bapp.cli` (Hydra) takes a few tenths of a second; a Ctrl-C then would
otherwise end the program with a traceback from deep inside an import.
Nothing has run yet then, so one line and exit code 130 say all there is to say.

Once :func:`bapp.cli.main` has returned, every result is on disk and nothing is left to
interrupt: Ctrl-C is ignored from then on. Without that, a Ctrl-C in the last milliseconds
(while the interpreter shuts down, after Python has put the default signal action back)
killed the process by SIGINT, exit status -2, with no message.

The console script itself is :func:`console`: :func:`main`, then a quick exit. Once the
atexit handlers have run (log files flushed and closed, child processes reaped) and the
standard streams are flushed, nothing is left for the interpreter's own shut-down to do but
tear down the loaded modules (numba, pandas, Hydra): 0.2-0.5 s on every command, skipped.
"""

from __future__ import annotations

import atexit
import os
import sys

from bapp.run import interrupts


def main() -> int:
    try:
        interrupts.terminate_raises()  # bapp.cli.main installs its own
        from bapp.cli import main as cli_main
    except KeyboardInterrupt as exc:
        interrupts.stay_deaf()  # a second Ctrl-C (a held key, a group signal) must not undo this exit
        print("bapp-run: interrupted before anything ran", file=sys.stderr)
        return interrupts.exit_code(exc)
    code = None
    try:
        code = cli_main()
    except KeyboardInterrupt as exc:
        # bapp.cli.main handles every interrupt while it works; one reaches here only in the
        # instant after it put the previous handlers back, when its work was done
        code = interrupts.exit_code(exc)
    finally:
        interrupts.stay_deaf()
    return code


def console() -> None:
    """The ``bapp-run`` console script (and ``python -m bapp.cli``): :func:`main`, then exit."""
    code = main()
    _quick_exit(code)


def _quick_exit(code) -> None:
    """Exit with ``code`` after the atexit handlers and a flush of stdout/stderr, without the
    interpreter's module teardown. Under a tracer, profiler or coverage (which write their
    output at the normal exit), and on any trouble, exit the normal way."""
    traced = sys.gettrace() is not None or sys.getprofile() is not None or "coverage" in sys.modules
    if traced or _still_running():
        sys.exit(code)
    try:
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except BaseException:  # noqa: BLE001 - e.g. stdout closed by the reader: the normal exit reports it
        sys.exit(code)
    os._exit(code if isinstance(code, int) else (0 if code is None else 1))


def _still_running() -> bool:
    """Whether anything is left for the normal exit to wind down: a non-daemon thread (it
    would be joined, and its threading-atexit hooks run, before the atexit handlers) or a
    child process. The joblib launcher leaves its loky executor so; skipping its shut-down
    hung the exit."""
    import threading

    main = threading.main_thread()
    if any(t is not main and not t.daemon for t in threading.enumerate()):
        return True
    mp = sys.modules.get("multiprocessing")
    return bool(mp is not None and mp.active_children())


if __name__ == "__main__":
    console()
