"""Exec wrapper: ``python -m rg_stack.deathsig SIGNUM PARENT_PID -- ARGV...``.

Asks Linux to send SIGNUM to this process when the thread that started it dies
(``prctl(PR_SET_PDEATHSIG)``, kept across ``execve``), checks that the parent is still
``PARENT_PID`` (it may have died before the prctl), then execs ARGV. ``rg up`` starts every
child through it, so that its children die with it even when it is killed with SIGKILL (they
run in their own sessions, so no terminal signal would reach them). Kept tiny: it imports only
the standard library and costs one interpreter start (~20 ms).
"""

from __future__ import annotations

import ctypes
import os
import sys

PR_SET_PDEATHSIG = 1
USAGE = "usage: python -m rg_stack.deathsig SIGNUM PARENT_PID -- ARGV..."


def set_parent_death_signal(signum: int) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG): {os.strerror(err)}")


def main(argv: list[str]) -> int:
    if len(argv) < 4 or argv[2] != "--":
        print(USAGE, file=sys.stderr)
        return 2
    try:
        signum, parent = int(argv[0]), int(argv[1])
    except ValueError:
        print(USAGE, file=sys.stderr)
        return 2
    set_parent_death_signal(signum)
    if os.getppid() != parent:  # the parent died before the prctl took effect
        return 1
    os.execvp(argv[3], argv[3:])
    return 127  # not reached


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
