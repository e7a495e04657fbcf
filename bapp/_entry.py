"""The ``bapp-run`` console script: :func:`bapp.cli.main`, with Ctrl-C safe from the first instant.

Importing :mod:`bapp.cli` (Hydra, pandas, pyarrow, numba) takes about a second; a Ctrl-C in
that second would otherwise end the program with a traceback from deep inside an import.
Nothing has run yet then, so one line and exit code 130 say all there is to say.
"""

from __future__ import annotations

import signal
import sys


def main() -> int:
    try:
        signal.signal(signal.SIGTERM, _terminated)  # bapp.cli.main installs its own
        from bapp.cli import main as cli_main
    except KeyboardInterrupt as exc:
        print("bapp-run: interrupted before anything ran", file=sys.stderr)
        return 128 + getattr(exc, "signum", signal.SIGINT)
    code = cli_main()
    if code >= 128:  # interrupted: stay deaf to further Ctrl-C while the interpreter exits
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code


class _Terminated(KeyboardInterrupt):
    signum = signal.SIGTERM


def _terminated(signum, frame):
    raise _Terminated()


if __name__ == "__main__":
    sys.exit(main())
