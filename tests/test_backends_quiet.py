"""Silencing of text written straight to file descriptors (pcbf_rt/backends/_quiet.py).

Tested: writes to a silenced descriptor vanish while the block runs and the descriptor is
restored after it; C stdio text still buffered at the end of the block is flushed to
/dev/null, not later to the real stream; only the given descriptors are affected; a disabled
instance redirects nothing; one instance serves many blocks; its descriptors are closed when
it is collected.
"""

from __future__ import annotations

import ctypes
import gc
import os
import sys

import numpy as np
import pytest

from pcbf_rt.backends import SolverOptions
from pcbf_rt.backends._quiet import SilencedOutput
from pcbf_rt.backends.base import QpStatus
from pcbf_rt.backends.osqp_ import OsqpBackend
from pcbf_rt.compiler import QpData

_libc = ctypes.CDLL(None)


def test_writes_to_a_silenced_descriptor_vanish_and_it_is_restored(
        capfd: pytest.CaptureFixture[str]) -> None:
    quiet = SilencedOutput((1,))
    os.write(1, b"before\n")
    with quiet:
        os.write(1, b"hidden\n")
    os.write(1, b"after\n")
    assert capfd.readouterr().out == "before\nafter\n"


def test_buffered_c_text_is_flushed_into_dev_null(capfd: pytest.CaptureFixture[str]) -> None:
    """stdout is a file under capture, so C's stdio buffers it: without the flush at exit it
    would reach the real stdout at the next flush."""
    quiet = SilencedOutput((1,))
    with quiet:
        _libc.printf(b"from C\n")
    _libc.fflush(None)
    os.write(1, b"end\n")
    assert capfd.readouterr().out == "end\n"


def test_only_the_given_descriptors_are_silenced(capfd: pytest.CaptureFixture[str]) -> None:
    with SilencedOutput((1,)):
        os.write(1, b"out\n")
        os.write(2, b"err\n")
    cap = capfd.readouterr()
    assert (cap.out, cap.err) == ("", "err\n")
    with SilencedOutput((1, 2)):
        os.write(1, b"out\n")
        os.write(2, b"err\n")
    cap = capfd.readouterr()
    assert (cap.out, cap.err) == ("", "")


def test_a_disabled_instance_redirects_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    loud = SilencedOutput((1, 2), enabled=False)
    assert loud.pairs == [] and loud.devnull is None
    with loud:
        os.write(1, b"out\n")
        os.write(2, b"err\n")
    cap = capfd.readouterr()
    assert (cap.out, cap.err) == ("out\n", "err\n")


def test_one_instance_serves_many_blocks(capfd: pytest.CaptureFixture[str]) -> None:
    quiet = SilencedOutput((1,))
    for i in range(3):
        with quiet:
            os.write(1, b"hidden\n")
        os.write(1, f"{i}\n".encode())
    assert capfd.readouterr().out == "0\n1\n2\n"


def test_its_descriptors_are_closed_when_collected() -> None:
    quiet = SilencedOutput((1, 2))
    fds = [quiet.devnull, *(saved for _, saved in quiet.pairs)]
    assert len(fds) == 3 and all(isinstance(fd, int) for fd in fds)
    for fd in fds:
        os.fstat(fd)  # open now
    del quiet
    gc.collect()
    for fd in fds:
        with pytest.raises(OSError):
            os.fstat(fd)


def test_the_python_streams_are_silenced_too_and_restored(
        capsys: pytest.CaptureFixture[str]) -> None:
    """Under capsys, sys.stdout is not descriptor 1: text printed through the interpreter's
    stream (as OSQP prints) must vanish as well, and only for the given descriptors."""
    out, err = sys.stdout, sys.stderr
    with SilencedOutput((1,)):
        print("hidden")
        print("kept", file=sys.stderr)
    assert (sys.stdout, sys.stderr) == (out, err)
    print("after")
    cap = capsys.readouterr()
    assert (cap.out, cap.err) == ("after\n", "kept\n")
    with SilencedOutput((1, 2), enabled=False):
        print("loud")
    assert capsys.readouterr().out == "loud\n"


def test_a_quiet_osqp_solve_prints_nothing_into_a_replaced_stdout(
        capsys: pytest.CaptureFixture[str]) -> None:
    """An interior optimum makes OSQP print "Polishing not needed" through sys.stdout."""
    qp = QpData(2.0 * np.eye(1), np.ones((1, 1), bool))
    qp.q[:] = [-0.6]
    qp.A[:] = [[1.0]]
    qp.lo[:], qp.hi[:] = -1.0, 1.0
    for quiet in (True, False):
        be = OsqpBackend(SolverOptions(quiet=quiet))
        be.setup(qp)
        assert be.solve() is QpStatus.SOLVED
        text = capsys.readouterr().out
        assert ("Polishing not needed" in text) is not quiet, text
