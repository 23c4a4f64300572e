"""Guards around native libraries: what they print goes where the caller wants it.

libigl writes its warnings with C++ streams on the process's file descriptor 1,
under Python's ``sys.stdout`` and out of its reach; on a command whose stdout is
machine-readable (``lbcore analyze --json``) one such line breaks the output.
:func:`stdout_to_stderr` points descriptor 1 at descriptor 2 for the duration of
a native call and flushes C's buffers before putting it back.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["stdout_to_stderr"]

log = logging.getLogger(__name__)

_LOCK = threading.Lock()


def _flush_c_streams() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to flush (not on this platform)
        pass


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send whatever native code writes to file descriptor 1 to descriptor 2 instead.

    Python's own ``sys.stdout`` is flushed first; C's stdio buffers are flushed
    before descriptor 1 is restored, so nothing written inside reaches stdout
    later. One redirection at a time (a lock), as the descriptors are the process's.
    """
    with _LOCK:
        try:
            sys.stdout.flush()
        except (OSError, ValueError, AttributeError):  # closed or absent: nothing to flush
            pass
        try:
            saved = os.dup(1)
        except OSError:  # no descriptor 1 at all: nothing to protect
            yield
            return
        try:
            os.dup2(2, 1)
            yield
        finally:
            _flush_c_streams()
            os.dup2(saved, 1)
            os.close(saved)
