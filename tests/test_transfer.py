"""The eigenbasis handover between two processes (``app.transfer``), without a window."""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import sys
import weakref
from multiprocessing import shared_memory

import numpy as np
import pytest

from app import transfer

SHAPE = (5000, 9)  # the basis is its first 7 columns: k of the pairs counted
KEPT: list[np.ndarray] = []  # arrays the 'engine' keeps to its end (only exit handlers free them)


def values() -> np.ndarray:
    return np.random.default_rng(1).standard_normal(SHAPE)


def exists(name: str) -> bool:
    """Whether a shared-memory block of this name can be opened."""
    try:
        shm = shared_memory.SharedMemory(name=name)
    except FileNotFoundError:
        return False
    shm.close()
    return True


def block_of(array: np.ndarray):
    while isinstance(array, np.ndarray):
        array = array.base
    return array


def mapped_here(name: str) -> bool:
    with open("/proc/self/maps") as f:
        return name in f.read()


def left_in_dev_shm(pid: int) -> list[str]:
    return [n for n in os.listdir("/dev/shm") if n.startswith(f"{transfer.PREFIX}{pid}_")]


# --- the 'engine': a second process that sends as the engine does -------------------------

class _Counting:
    """The sending end of a pipe, noting the kind of each message it sends."""

    def __init__(self, conn) -> None:
        self.conn, self.kinds = conn, []

    def send(self, message) -> None:
        self.kinds.append(message[0])
        self.conn.send(message)


def _engine(conn) -> None:
    from lbcore.eigen import Eigenbasis

    held: dict[str, np.ndarray] = {}
    while (request := conn.recv()) is not None:
        op, args = request
        if op == "basis":
            order, shared, chunk = args
            if order == "in shared memory":  # as the engine's eigensolver leaves it
                held["block"] = transfer.SHARED.allocate(SHAPE)
                held["block"][...] = values()
                vectors = held["block"][:, :7]
            else:
                vectors = np.asarray(values()[:, :7], order=order)
            basis = Eigenbasis(np.arange(7.0), vectors, "block", 1e-9)
            transfer.CHUNK_BYTES = chunk
            counting = _Counting(conn)
            for item in [("stage", 3, "x"), ("eigen", 3, ("ops", basis, "extra")),
                         ("done", 3, 1.5)]:
                transfer.send_item(counting, item, shared=shared)
            del basis, vectors
            conn.send(("sent", 0, counting.kinds))
        elif op == "write":  # on the engine's array, after it was sent
            held["block"][0, 0] = args
            conn.send(("written", 0, None))
        elif op == "allocate":  # a block never sent, kept until the process ends
            KEPT.append(transfer.SHARED.allocate((1000, 4)))
            conn.send(("allocated", 0, transfer.SHARED.pending()))
        elif op == "send-one":  # a block sent, the engine letting go of its array at once
            a = transfer.SHARED.allocate((1000, 4))
            a[...] = 1.0
            transfer.send_item(conn, ("eigen", 1, (None, Eigenbasis(np.zeros(4), a, "x", 0.0),
                                                   None)))
        elif op == "wait-for-sigterm":
            transfer.exit_on_terminate()
            conn.send(("ready", 0, None))


@pytest.fixture(scope="module")
def engine():
    ctx = mp.get_context("spawn")  # as the viewer starts its engine
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_engine, args=(there,), daemon=True)
    proc.start()
    there.close()
    yield here
    here.send(None)
    proc.join(10)


def until(items, kind):
    """The items up to and including the first of ``kind``."""
    got = []
    for item in items:
        got.append(item)
        if item[0] == kind:
            return got
    raise AssertionError(f"no {kind!r} among {[k for k, _, _ in got]}")


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("order", ["C", "F", "in shared memory"])
def test_eigenbases_cross_to_the_window_whole(engine, shared, order):
    engine.send(("basis", (order, shared, 3 * 8 * SHAPE[0])))  # pieces of three columns
    items = transfer.receive_items(engine)
    got = until(items, "sent")
    kinds_sent = got[-1][2]
    if shared:  # one message, the vectors' memory shared
        assert kinds_sent == ["stage", "eigen-shm", "done"]
    else:
        assert kinds_sent.count("eigen-part") == 3  # 7 columns in pieces of 3
    assert [k for k, _, _ in got] == ["stage", "eigen", "done", "sent"]
    ops, back, extra = got[1][2]
    assert ops == "ops" and extra == "extra"
    assert back.solver == "block" and back.max_residual == 1e-9
    np.testing.assert_array_equal(back.vectors, values()[:, :7])
    np.testing.assert_array_equal(back.values, np.arange(7.0))
    if not shared:
        return
    block = block_of(back.vectors)
    assert not back.vectors.flags.writeable
    assert not exists(block.name)  # unlinked as soon as it was attached
    if order == "in shared memory":  # mapped, not copied: the same pages as the engine's
        engine.send(("write", 42.0))
        until(items, "written")
        assert back.vectors[0, 0] == 42.0
    # nothing is left once the window lets go of the basis: neither name nor mapping
    name, alive = block.name, weakref.ref(block)
    del block, back, got
    gc.collect()
    assert alive() is None
    if sys.platform == "linux":
        assert not mapped_here(name)


def test_partial_bases_of_one_block_are_attached_once(engine):
    """Views of one block sent one after another map the same pages, though its name is gone."""
    from lbcore.eigen import Eigenbasis

    here, there = mp.Pipe()
    a = transfer.SHARED.allocate((2000, 6))
    a[...] = np.arange(12000.0).reshape(2000, 6, order="F")
    for cols in (2, 4, 6):
        transfer.send_item(there, ("eigen", 5, (None, Eigenbasis(np.zeros(cols), a[:, :cols],
                                                                  "x", 0.0), None)))
    transfer.send_item(there, ("done", 5, 0.1))
    there.close()
    got = list(transfer.receive_items(here))
    assert [k for k, _, _ in got] == ["eigen"] * 3 + ["done", "exit"]
    bases = [item[2][1].vectors for item in got[:3]]
    assert len({id(block_of(v)) for v in bases}) == 1  # one mapping
    for cols, v in zip((2, 4, 6), bases, strict=True):
        np.testing.assert_array_equal(v, a[:, :cols])
    assert not exists(block_of(bases[0]).name)


def test_a_block_never_sent_goes_with_its_last_array():
    shared = transfer.SharedArrays()
    a = shared.allocate((100, 6))
    block, offset = shared.locate(a[:, 2:5])
    assert offset == 2 * 100 * 8 and block.size >= 100 * 6 * 8
    assert block.name.startswith(f"{transfer.PREFIX}{os.getpid()}_")
    assert shared.locate(np.ones((100, 6))) is None  # not one of its arrays
    assert transfer.SHARED.locate(a) is None  # another allocator's
    name = block.name
    del block
    view = a[10:, 1:]
    del a
    assert exists(name)  # the view keeps it
    del view
    gc.collect()
    assert not exists(name) and shared.pending() == []


def test_a_basis_in_pieces_is_not_held_by_the_receiver():
    from lbcore.eigen import Eigenbasis

    here, there = mp.Pipe()
    basis = Eigenbasis(np.zeros(3), np.ones((100, 3)), "x", 0.0)
    transfer.send_item(there, ("eigen", 1, (None, basis, None)), shared=False)
    items = transfer.receive_items(here)
    kind, _, (_, back, _) = next(items)
    assert kind == "eigen"
    alive = weakref.ref(back.vectors)
    del back
    gc.collect()
    assert alive() is None  # the generator, waiting for the next message, holds nothing


def test_blocks_left_are_unlinked_when_the_engine_exits():
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_engine, args=(there,), daemon=True)
    proc.start()
    there.close()
    here.send(("allocate", None))  # being written, say
    (_, _, kept), = until(iter(here.recv, None), "allocated")
    here.send(("send-one", None))
    kind, _, payload = here.recv()  # sent, but never attached
    assert kind == "eigen-shm"
    sent = payload[3]
    assert exists(sent) and all(exists(n) for n in kept)
    here.send(None)
    proc.join(20)
    assert proc.exitcode == 0
    assert not exists(sent) and not any(exists(n) for n in kept)


@pytest.mark.skipif(os.name == "nt", reason="Windows ends processes outright")
def test_a_terminated_engine_unlinks_its_blocks():
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_engine, args=(there,), daemon=True)
    proc.start()
    there.close()
    here.send(("wait-for-sigterm", None))
    until(iter(here.recv, None), "ready")
    here.send(("allocate", None))
    (_, _, kept), = until(iter(here.recv, None), "allocated")
    assert kept and all(exists(n) for n in kept)
    proc.terminate()
    proc.join(20)
    assert proc.exitcode == 128 + 15  # by its exit handlers, not killed
    assert not any(exists(n) for n in kept)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["asked", "terminated"])
def test_stopping_the_engine_mid_solve_leaves_no_block(how):
    """As the window closes: stop asked, half a second, then SIGTERM (at once if "terminated",
    as when the solve goes on longer); the bases sent are never read."""
    from app.engine import Job, serve
    from app.state import ViewerState

    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=serve, args=(there,), daemon=True)
    proc.start()
    there.close()
    here.send(Job(1, ViewerState(grid=32, kmax=100, k=20)))  # 3,209 vertices
    names = []
    while not names:
        kind, _, payload = here.recv()
        assert kind not in ("error", "done"), payload
        if kind == "eigen-shm":  # a basis (partial or whole), not attached
            names.append(payload[3])
    if how == "asked":
        here.send(None)
        proc.join(0.5)
    if proc.is_alive():
        proc.terminate()
    proc.join(20)
    assert proc.exitcode is not None  # (late in its exit a SIGTERM kills it outright)
    assert not any(exists(n) for n in names)
    if os.path.isdir("/dev/shm"):
        assert left_in_dev_shm(proc.pid) == []


_SIGTERM_SELF = r"""
import os, signal, sys
from app import transfer
transfer.exit_on_terminate()
if sys.argv[1] == "ending":
    transfer.exiting()
os.kill(os.getpid(), signal.SIGTERM)
print("still here", flush=True)
"""


@pytest.mark.skipif(os.name == "nt", reason="no SIGTERM handler on Windows")
def test_a_sigterm_ends_the_engine_unless_it_is_ending_by_itself_already():
    import subprocess

    def run(mode):
        return subprocess.run([sys.executable, "-c", _SIGTERM_SELF, mode], capture_output=True,
                              text=True, timeout=60, cwd=os.path.dirname(os.path.dirname(
                                  os.path.abspath(__file__))))

    working = run("working")
    assert working.returncode == 128 + 15 and "still here" not in working.stdout
    assert "Traceback" not in working.stderr
    ending = run("ending")  # the exit handlers are running: the signal must not cut them
    assert ending.returncode == 0 and "still here" in ending.stdout, ending.stderr
