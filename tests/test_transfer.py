"""app/transfer.py: eigenbases cross from the engine process to the window whole."""

import numpy as np
import pytest


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("order", ["C", "F", "in shared memory"])
def test_eigenbases_cross_to_the_window_whole(shared, order):
    import multiprocessing as mp
    import threading

    from app import transfer
    from lbcore.eigen import Eigenbasis

    here, there = mp.Pipe()
    rng = np.random.default_rng(1)
    values = rng.standard_normal((5000, 9))
    if order == "in shared memory":  # as the engine's eigensolver leaves it
        block = transfer.SHARED.allocate((5000, 9))
        block[...] = values
        vectors = block[:, :7]  # a view: the basis is k of the pairs counted
    else:
        vectors = np.asarray(values[:, :7], order=order)
    basis = Eigenbasis(np.arange(7.0), vectors, "block", 1e-9)
    old = transfer.CHUNK_BYTES
    transfer.CHUNK_BYTES = 3 * 8 * 5000  # three columns a piece
    sent = []

    class Counting:  # the sending end, counting what it sends
        def send(self, message):
            sent.append(message)
            there.send(message)

        def fileno(self):
            return there.fileno()

    def produce():
        for item in [("stage", 3, "x"), ("eigen", 3, ("ops", basis, "extra")),
                     ("done", 3, 1.5)]:
            transfer.send_item(Counting(), item, shared=shared)
        there.close()

    sender = threading.Thread(target=produce)  # a pipe holds only ~64 KB unread
    try:
        sender.start()
        got = list(transfer.receive_items(here))
        sender.join()
    finally:
        transfer.CHUNK_BYTES = old
    kinds_sent = [m[0] for m in sent]
    if shared:  # one message, the vectors' memory shared
        assert kinds_sent == ["stage", "eigen-fd", "done"]
    else:
        assert kinds_sent.count("eigen-part") == 3  # 7 columns in pieces of 3
    kinds = [k for k, _, _ in got]
    assert kinds == ["stage", "eigen", "done", "exit"]
    ops, back, extra = got[1][2]
    assert ops == "ops" and extra == "extra"
    assert back.solver == "block" and back.max_residual == 1e-9
    np.testing.assert_array_equal(back.vectors, values[:, :7])
    np.testing.assert_array_equal(back.values, basis.values)
    if shared and order == "in shared memory":  # mapped, not copied: the same pages
        block[0, 0] = 42.0
        assert back.vectors[0, 0] == 42.0 and not back.vectors.flags.writeable


def test_shared_arrays_are_found_and_their_files_closed_with_them():
    import gc
    import os

    from app.transfer import SharedArrays

    shared = SharedArrays()
    a = shared.allocate((100, 6))
    fd, offset, size = shared.locate(a[:, 2:5])
    assert offset == 2 * 100 * 8 and size == 100 * 6 * 8
    assert shared.locate(np.ones((100, 6))) is None  # not one of its arrays
    os.fstat(fd)  # open while the array lives
    del a
    gc.collect()
    shared.locate(np.ones(3))  # prunes
    with pytest.raises(OSError):
        os.fstat(fd)
