"""Silencing of solver messages printed from C/C++ straight to stdout or stderr."""

from __future__ import annotations

import ctypes
import os
import sys

_libc = ctypes.CDLL(None)


class _Discard:
    """A text stream that drops what it is given (stands in for ``sys.stdout``/``stderr``)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


_DISCARD = _Discard()


class SilencedOutput:
    """Context manager redirecting file descriptors (1 = stdout, 2 = stderr) to /dev/null.

    C's stdio buffers are flushed before the descriptors are restored, so buffered solver text
    goes to /dev/null too. The matching Python streams (``sys.stdout`` for 1, ``sys.stderr``
    for 2) are replaced by a discarding stream as well: some extensions (OSQP) print through
    the interpreter's stream, which a notebook, a logging setup or a test's capture may have
    pointed somewhere other than the descriptor. The cost is two ``dup2`` calls per descriptor
    and a flush per use, small against a solve. Text written to the same descriptors or
    streams by other threads during a solve is lost as well; ``SolverOptions(quiet=False)``
    keeps solver output instead.
    """

    def __init__(self, fds: tuple[int, ...], enabled: bool = True) -> None:
        self.pairs: list[tuple[int, int]] = []
        self.devnull: int | None = None
        self.streams = tuple(name for fd, name in ((1, "stdout"), (2, "stderr")) if fd in fds)
        self.saved: list[object] = [None] * len(self.streams)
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
            for i, name in enumerate(self.streams):
                self.saved[i] = getattr(sys, name)
                setattr(sys, name, _DISCARD)

    def __exit__(self, *exc: object) -> None:
        if self.devnull is not None:
            for i, name in enumerate(self.streams):
                setattr(sys, name, self.saved[i])
                self.saved[i] = None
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
