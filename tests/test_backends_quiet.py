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

import pytest

from pcbf_rt.backends._quiet import SilencedOutput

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
