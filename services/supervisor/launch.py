"""Child launcher: ``python -m services.supervisor.launch <parent-pid> <module> [args...]``.

Arms PR_SET_PDEATHSIG (SIGKILL when the supervisor dies, even by ``kill -9``) in the child,
single-threaded, before anything else runs — doing it in a ``preexec_fn`` of the multi-threaded
supervisor could deadlock — then runs the service module as ``__main__``.
"""

from __future__ import annotations

import ctypes
import os
import runpy
import signal
import sys

PR_SET_PDEATHSIG = 1


def main() -> None:
    parent = int(sys.argv[1])
    module = sys.argv[2]
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the supervisor died before we armed the signal
        sys.exit(1)
    sys.argv = [module] + sys.argv[3:]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
