"""Silencing of solver messages printed from C/C++ straight to stdout or stderr."""

from __future__ import annotations

import ctypes
import os

_libc = ctypes.CDLL(None)


class SilencedOutput:
    """Context manager redirecting file descriptors (1 = stdout, 2 = stderr) to /dev/null.

    C's stdio buffers are flushed before the descriptors are restored, so buffered solver text
    goes to /dev/null too. The cost is two ``dup2`` calls per descriptor and a flush per use,
    small against a solve. Text written to the same descriptors by other threads during a
    solve is lost as well;
    ``SolverOptions(quiet=False)`` keeps solver output instead.
    """

    def __init__(self, fds: tuple[int, ...], enabled: bool = True) -> None:
        self.pairs: list[tuple[int, int]] = []
        self.devnull: int | None = None
        if not enabled:
            return
        try:
            self.devnull = os.open(os.devnull, os.O_WRONLY)
            self.pairs = [(fd, os.dup(fd)) for fd in fds]
        except OSError:
            self.pairs = []

    def __enter__(self) -> None:
        if self.devnull is not None:
            for fd, _ in self.pairs:
                os.dup2(self.devnull, fd)

    def __exit__(self, *exc: object) -> None:
        if self.pairs:
            _libc.fflush(None)
            for fd, saved in self.pairs:
                os.dup2(saved, fd)

    def __del__(self) -> None:
        for fd in [self.devnull, *(saved for _, saved in self.pairs)]:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
