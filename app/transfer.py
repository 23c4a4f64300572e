"""How the engine's results cross to the window: an eigenbasis by shared memory.

Everything is pickled through the pipe but an eigenbasis's vectors. A basis is
48 MB at 20,081 vertices × 300 modes (108 MB at 45,225). The engine's eigensolver
writes it straight into a named shared-memory block (:class:`SharedArrays`, on
:class:`multiprocessing.shared_memory.SharedMemory`); the block's name and the
basis's place in it cross the pipe, and the window attaches the same pages: no
copy on either side. Pickled through the pipe the same basis costs 0.07 s to
send and as much to receive (see ``docs/performance.md``).

Who removes a block's name:

* the window, as soon as it has attached the block (the pages stay while they
  are mapped, and go when the last array on them does);
* the engine, when its last array on a block that it never sent dies;
* the engine at its exit (SIGTERM included, see :func:`exit_on_terminate`),
  for every block it made whose name may be left (sent but not yet attached, or
  still being written);
* the resource tracker the two processes share, for a process killed outright:
  it unlinks what is left once both are gone.

Where named shared memory is missing, or ``/dev/shm`` has no room for a block
(writing a block past its size would kill the engine with SIGBUS), the vectors
go through the pipe in column pieces of :data:`CHUNK_BYTES`, so that unpickling
(which holds the GIL) never freezes the window long.
"""

from __future__ import annotations

import atexit
import logging
import os
import secrets
import signal
import sys
import weakref
from collections.abc import Iterator
from dataclasses import replace
from multiprocessing import shared_memory

import numpy as np

__all__ = ["CHUNK_BYTES", "PREFIX", "SharedArrays", "SHARED", "exit_on_terminate", "exiting",
           "send_item", "receive_items"]

log = logging.getLogger(__name__)

#: Eigenvectors sent through the pipe go in pieces of about this many bytes.
CHUNK_BYTES = 2 * 2**20

#: Block names are ``f"{PREFIX}{pid}_{8 hex digits}"``, ``pid`` the creating process's.
PREFIX = "lbv"


class _Block:
    """One shared-memory block, mapped while any numpy array on it lives.

    Arrays on the block are made through ``__array_interface__`` (:meth:`array`),
    so that each of them, and each view of them, keeps the block alive; when the
    last one goes, the block is closed (its mapping released), and in the process
    that made it its name is unlinked too if it was never sent.

    Parameters
    ----------
    shm : SharedMemory
        The block, created or attached.
    readonly : bool
        Whether arrays on it are read-only (the window's are).
    names : set of str, optional
        The creating allocator's record of names still to unlink (None where the
        block was attached).
    """

    def __init__(self, shm: shared_memory.SharedMemory, readonly: bool,
                 names: set[str] | None) -> None:
        self.shm = shm
        self.name = shm.name
        self.sent = False
        self._names = names
        self._pages = np.frombuffer(shm.buf, dtype=np.uint8)  # holds the mapping
        self.address = int(self._pages.ctypes.data)
        self.size = int(self._pages.size)
        self.__array_interface__ = {"data": (self.address, readonly), "shape": (self.size,),
                                    "typestr": "|u1", "version": 3}

    @property
    def made_here(self) -> bool:
        """Whether this process created the block (and so answers for its name)."""
        return self._names is not None

    def array(self, shape: tuple[int, ...], strides: tuple[int, ...] | None = None,
              offset: int = 0, order: str = "F") -> np.ndarray:
        """A float64 array on the block (``ValueError`` if it does not fit)."""
        return np.ndarray(shape, dtype=np.float64, buffer=np.asarray(self), offset=offset,
                          strides=strides, order=order)

    def unlink(self) -> None:
        """Remove the block's name (the pages stay while mapped); no error if gone."""
        try:
            self.shm.unlink()
        except FileNotFoundError:
            pass
        if self._names is not None:
            self._names.discard(self.name)

    def __del__(self) -> None:
        try:
            if self.made_here and not self.sent:
                self.unlink()
            self._pages = None
            self.shm.close()
        except Exception:  # noqa: BLE001 - at interpreter exit the modules may be gone
            pass


def _room(size: int) -> bool:
    """Whether ``/dev/shm`` (where it is the blocks' file system) has ``size`` bytes free."""
    try:
        st = os.statvfs("/dev/shm")
    except (AttributeError, OSError):  # no such mount (macOS, Windows): kernel memory
        return True
    return st.f_bavail * st.f_frsize >= size


class SharedArrays:
    """Allocates float64 arrays in named shared memory, one block each, and finds them again.

    A process's blocks are named ``f"{PREFIX}{pid}_…"``. Each allocator keeps the
    names it made and has not unlinked; they are unlinked at the process's exit
    (``atexit``, registered with the first block).
    """

    def __init__(self) -> None:
        # Set operations are atomic under the GIL: no lock, so that a block's
        # __del__ (run by whichever thread drops it) can never wait on one.
        self._names: set[str] = set()
        self._available: bool | None = None
        self._warned = False
        self._at_exit = False
        self._last_sent: _Block | None = None

    def available(self) -> bool:
        """Whether this system has named shared memory (probed once)."""
        if self._available is None:
            try:
                probe = shared_memory.SharedMemory(create=True, size=8)
            except (OSError, ImportError) as exc:
                log.info("no named shared memory (%s): bases go through the pipe", exc)
                self._available = False
            else:
                probe.close()
                probe.unlink()
                self._available = True
        return self._available

    def allocate(self, shape: tuple[int, ...], order: str = "F") -> np.ndarray:
        """An uninitialised float64 array of ``shape`` in shared memory.

        A private array instead where there is no shared memory or no room for
        the block (``send_item`` then sends it through the pipe).
        """
        nbytes = max(8, int(np.prod(shape)) * 8)
        if not self.available() or not _room(nbytes):
            self._fall_back(f"no room for {nbytes / 1e6:.0f} MB in /dev/shm")
            return np.empty(shape, order=order)
        for _ in range(8):
            name = f"{PREFIX}{os.getpid()}_{secrets.token_hex(4)}"
            try:
                shm = shared_memory.SharedMemory(name=name, create=True, size=nbytes)
                break
            except FileExistsError:
                continue
            except OSError as exc:
                self._fall_back(str(exc))
                return np.empty(shape, order=order)
        else:
            raise FileExistsError(f"no free shared-memory name of the form {PREFIX}{os.getpid()}_")
        self._names.add(name)
        if not self._at_exit:
            atexit.register(self.unlink_all)
            self._at_exit = True
        return _Block(shm, readonly=False, names=self._names).array(shape, order=order)

    def _fall_back(self, why: str) -> None:
        if not self._warned:
            log.warning("eigenbases go through the pipe instead of shared memory: %s", why)
            self._warned = True

    def locate(self, array: np.ndarray) -> tuple[_Block, int] | None:
        """``(block, byte offset)`` of one of this allocator's blocks ``array`` lies in, or None."""
        if array.size == 0:
            return None
        block = array
        while isinstance(block, np.ndarray):
            block = block.base
        if not isinstance(block, _Block) or block._names is not self._names:
            return None
        start = array.__array_interface__["data"][0]
        spans = list(zip(array.shape, array.strides, strict=True))
        low = start + sum(min(0, (n - 1) * s) for n, s in spans)
        high = start + sum(max(0, (n - 1) * s) for n, s in spans) + array.itemsize
        inside = block.address <= low < high <= block.address + block.size
        if array.dtype != np.float64 or not inside:
            return None
        return block, start - block.address

    def sent(self, block: _Block) -> None:
        """Note that ``block`` went to a receiver, who unlinks its name from now on."""
        block.sent = True
        if os.name == "nt":  # a Windows block lives only while a handle on it is open:
            self._last_sent = block  # kept until the next is sent, for the window to attach

    def unlink_all(self) -> None:
        """Unlink every name this allocator made and did not unlink (any still there)."""
        for name in list(self._names):
            self._names.discard(name)
            try:
                shm = shared_memory.SharedMemory(name=name)
            except (FileNotFoundError, OSError):
                continue  # its receiver unlinked it already
            try:
                shm.unlink()
            except FileNotFoundError:
                pass
            finally:
                shm.close()

    def pending(self) -> list[str]:
        """The names this allocator made whose unlinking is still its own or unknown."""
        return sorted(self._names)


#: The engine process's allocator (the eigensolver writes its bases here).
SHARED = SharedArrays()


def exit_on_terminate() -> None:
    """Make SIGTERM end this process as an exit does, its exit handlers run.

    So the blocks of :data:`SHARED` are unlinked when the window terminates its
    engine (it does if the engine does not stop within half a second of being
    asked, as in the middle of a solve). Call it from the main thread; a no-op
    where there is no SIGTERM to catch (Windows ends processes outright).
    """
    if os.name == "nt":
        return
    signal.signal(signal.SIGTERM, _terminated)


#: Set once this process is on its way out: a SIGTERM then changes nothing.
_exiting = False


def exiting() -> None:
    """Say that this process is ending by itself (its exit handlers will run).

    A SIGTERM after this is ignored: raised as ``SystemExit`` inside an exit
    handler, it would stop that handler half-way and print a traceback. When the
    window dies, its engine sees the pipe close and gets the parent-death SIGTERM at
    nearly the same moment.
    """
    global _exiting
    _exiting = True


def _terminated(signum: int, frame) -> None:
    if _exiting:
        return
    exiting()  # a second SIGTERM while this one unwinds: ignored too
    sys.exit(128 + signum)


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
    if where is None and shared and vectors.size and SHARED.available():
        vectors = _copy_to_shared(vectors)
        where = SHARED.locate(vectors)
    if where is not None:
        block, offset = where
        SHARED.sent(block)  # before the message: the receiver may unlink it at once
        conn.send(("eigen-shm", generation,
                   (ops, head, extra, block.name, vectors.shape, vectors.strides, offset)))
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


def _attach(name: str, known: dict[str, weakref.ref]) -> _Block:
    """The block ``name``: the one already attached, else attached now and unlinked."""
    ref = known.get(name)
    block = ref() if ref is not None else None
    if block is not None:
        return block
    shm = shared_memory.SharedMemory(name=name)
    block = _Block(shm, readonly=True, names=None)
    block.unlink()  # mapped now: the pages live as long as arrays on them do
    for key in [key for key, r in known.items() if r() is None]:
        del known[key]
    known[name] = weakref.ref(block)
    return block


def _arrival(generation: int, payload: tuple, known: dict[str, weakref.ref],
             held: dict[str, _Block]) -> tuple[str, int, object]:
    """The ``eigen`` (or ``error``) item of an ``eigen-shm`` message; its block into ``held``."""
    ops, head, extra, name, shape, strides, offset = payload
    try:
        block = _attach(name, known)
        vectors = block.array(shape, strides=strides, offset=offset)
    except (OSError, ValueError) as exc:
        return ("error", generation, f"the eigenvectors did not arrive: {exc}")
    held["block"] = block
    return ("eigen", generation, (ops, replace(head, vectors=vectors), extra))


def _assembled(building: list) -> tuple[str, int, object]:
    """The ``eigen`` item of a basis sent in pieces (``building`` is emptied)."""
    generation, ops, head, extra, vectors, _ = building
    building.clear()
    return ("eigen", generation, (ops, replace(head, vectors=vectors), extra))


def receive_items(conn) -> Iterator[tuple[str, int, object]]:
    """What :func:`send_item` sent, put back together; ``("exit", 0, None)`` at the end.

    A basis sent by shared memory arrives as a read-only array on the sender's
    pages. Partial bases of one solve are views of one block: it is attached once,
    and held here until its job ends (``done`` or ``error``) or another block comes.
    Items are yielded with no reference kept here, so the window alone decides how
    long a basis lives.
    """
    known: dict[str, weakref.ref] = {}
    held: dict[str, _Block] = {}  # "block": the block of the job in progress
    building = None  # [generation, ops, head, extra, vectors, columns filled]
    while True:
        try:
            kind, generation, payload = conn.recv()
        except (EOFError, OSError):
            yield ("exit", 0, None)
            return
        if kind == "eigen-shm":
            yield _arrival(generation, payload, known, held)
            continue
        if kind in ("done", "error"):
            held.clear()
        if kind == "eigen-head":
            ops, head, extra, shape, order = payload
            building = [generation, ops, head, extra, np.empty(shape, order=order), 0]
            del ops, head, extra
            if shape[1] == 0:
                kind, payload = "eigen-part", np.empty((shape[0], 0))
            else:
                continue
        if kind == "eigen-part":
            if not building or building[0] != generation:
                continue  # a piece of a basis whose header was not seen
            done = building[5]
            building[4][:, done:done + payload.shape[1]] = payload
            building[5] = done + payload.shape[1]
            if building[5] < building[4].shape[1]:
                continue
            payload = None
            yield _assembled(building)
            continue
        yield (kind, generation, payload)
