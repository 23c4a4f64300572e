"""How the engine's results cross to the window: an eigenbasis by shared memory.

Everything is pickled through the pipe but an eigenbasis's vectors. A basis is
48 MB at 20,081 vertices × 300 modes (108 MB at 45,225). The engine's eigensolver
writes it straight into an anonymous shared-memory file
(:class:`SharedArrays`, ``memfd_create``); its file descriptor crosses the pipe
(``SCM_RIGHTS``) and the window maps the same pages: no copy on either side, no
name to clean up (the memory goes when the last mapping does). Pickled through
the pipe, the same basis cost 0.07 s to send and as much to receive, and a named
shared-memory block that is copied in and out still 0.08 s (page faults on fresh
pages, on both sides).

Where anonymous shared memory is missing (not Linux) the vectors go through the
pipe in column pieces of :data:`CHUNK_BYTES`, so that unpickling (which holds the
GIL) never freezes the window long.
"""

from __future__ import annotations

import logging
import mmap
import os
import threading
import weakref
from collections.abc import Iterator
from dataclasses import replace
from multiprocessing import reduction

import numpy as np

__all__ = ["CHUNK_BYTES", "SharedArrays", "SHARED", "send_item", "receive_items"]

log = logging.getLogger(__name__)

#: Eigenvectors sent through the pipe go in pieces of about this many bytes.
CHUNK_BYTES = 2 * 2**20


class SharedArrays:
    """Allocates float64 arrays in anonymous shared memory and finds them again.

    Each array has a file of its own (``memfd_create``); the file descriptor is
    kept while the array (or any view of it) lives, so that it can be sent to
    another process, and closed after.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._blocks: list[tuple[weakref.ref, int, int, int]] = []  # (array, fd, address, size)

    @staticmethod
    def available() -> bool:
        """Whether this system has anonymous shared memory files."""
        return hasattr(os, "memfd_create")

    def allocate(self, shape: tuple[int, ...], order: str = "F") -> np.ndarray:
        """An uninitialised float64 array of ``shape`` in shared memory (or not, if unavailable)."""
        if not self.available():
            return np.empty(shape, order=order)
        size = max(8, int(np.prod(shape)) * 8)
        fd = os.memfd_create("lbviewer-basis", os.MFD_CLOEXEC)
        try:
            os.ftruncate(fd, size)
            block = mmap.mmap(fd, size)
        except OSError:
            os.close(fd)
            raise
        array = np.ndarray(shape, dtype=np.float64, buffer=block, order=order)
        with self._lock:
            self._prune()
            self._blocks.append((weakref.ref(array), fd, array.ctypes.data, size))
        return array

    def locate(self, array: np.ndarray) -> tuple[int, int, int] | None:
        """``(fd, byte offset, file size)`` of the shared array ``array`` lies in, or None."""
        start = array.__array_interface__["data"][0]
        if array.size == 0:
            return None
        low = start + sum(min(0, (n - 1) * s) for n, s in zip(array.shape, array.strides,
                                                               strict=True))
        high = start + sum(max(0, (n - 1) * s) for n, s in zip(array.shape, array.strides,
                                                                strict=True)) + 8
        with self._lock:
            self._prune()
            for ref, fd, address, size in self._blocks:
                if ref() is not None and address <= low and high <= address + size:
                    return fd, start - address, size
        return None

    def _prune(self) -> None:
        alive = []
        for entry in self._blocks:
            if entry[0]() is None:
                os.close(entry[1])
            else:
                alive.append(entry)
        self._blocks = alive


#: The engine process's allocator (the eigensolver writes its bases here).
SHARED = SharedArrays()


def send_item(conn, item: tuple[str, int, object], shared: bool = True) -> None:
    """Send one pipeline item; an eigenbasis's vectors by shared memory if they can be.

    ``shared=False`` sends them through the pipe in pieces (as where shared memory
    is missing). Vectors not allocated by :data:`SHARED` are copied into a new
    shared array first.
    """
    kind, generation, payload = item
    if kind != "eigen":
        conn.send(item)
        return
    ops, basis, extra = payload
    vectors = basis.vectors
    head = replace(basis, vectors=np.empty((vectors.shape[0], 0)))
    where = SHARED.locate(vectors) if shared else None
    if where is None and shared and SHARED.available() and vectors.size:
        vectors = _copy_to_shared(vectors)
        where = SHARED.locate(vectors)
    if where is not None:
        fd, offset, size = where
        conn.send(("eigen-fd", generation,
                   (ops, head, extra, vectors.shape, vectors.strides, offset, size)))
        reduction.send_handle(conn, fd, None)
        return
    order = "F" if vectors.flags.f_contiguous else "C"
    conn.send(("eigen-head", generation, (ops, head, extra, vectors.shape, order)))
    step = max(1, CHUNK_BYTES // max(1, 8 * vectors.shape[0]))
    for start in range(0, vectors.shape[1], step):
        piece = vectors[:, start:start + step]
        conn.send(("eigen-part", generation, np.asarray(piece, order=order)))


def _copy_to_shared(vectors: np.ndarray) -> np.ndarray:
    order = "F" if vectors.flags.f_contiguous else "C"
    out = SHARED.allocate(vectors.shape, order=order)
    out[...] = vectors
    return out


def _map(fd: int, size: int, shape: tuple[int, ...], strides: tuple[int, ...],
         offset: int) -> np.ndarray:
    """The sender's array, mapped read-only from its shared file (``fd`` is closed)."""
    try:
        block = mmap.mmap(fd, size, access=mmap.ACCESS_READ)
    finally:
        os.close(fd)
    return np.ndarray(shape, dtype=np.float64, buffer=block, offset=offset, strides=strides)


def receive_items(conn) -> Iterator[tuple[str, int, object]]:
    """What :func:`send_item` sent, put back together; ``("exit", 0, None)`` at the end."""
    building = None  # (generation, ops, head, extra, vectors, columns filled)
    while True:
        try:
            kind, generation, payload = conn.recv()
            if kind == "eigen-fd":
                fd = reduction.recv_handle(conn)
        except (EOFError, OSError):
            yield ("exit", 0, None)
            return
        if kind == "eigen-fd":
            ops, head, extra, shape, strides, offset, size = payload
            try:
                vectors = _map(fd, size, shape, strides, offset)
            except (OSError, ValueError) as exc:
                yield ("error", generation, f"the eigenvectors did not arrive: {exc}")
                continue
            yield ("eigen", generation, (ops, replace(head, vectors=vectors), extra))
            continue
        if kind == "eigen-head":
            ops, head, extra, shape, order = payload
            building = [generation, ops, head, extra, np.empty(shape, order=order), 0]
            if shape[1] == 0:
                kind, payload = "eigen-part", np.empty((shape[0], 0))
            else:
                continue
        if kind == "eigen-part":
            if building is None or building[0] != generation:
                continue  # a piece of a basis whose header was not seen
            done = building[5]
            building[4][:, done:done + payload.shape[1]] = payload
            building[5] = done + payload.shape[1]
            if building[5] < building[4].shape[1]:
                continue
            gen, ops, head, extra, vectors, _ = building
            building = None
            yield ("eigen", gen, (ops, replace(head, vectors=vectors), extra))
            continue
        yield (kind, generation, payload)
