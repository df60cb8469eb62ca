"""The GIL is released while Rust works: two meshes at once from two threads give the
sequential results, and other Python threads keep running meanwhile."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import circmesh
import numpy as np
from conftest import torus


def test_two_meshes_at_once_equal_sequential(kitten):
    other = torus(8_000, seed=5)
    jobs = [
        (kitten, {"backend": "cpu"}),
        (other, {"backend": "cpu", "tile_points": 3_000}),
    ]
    sequential = [circmesh.mesh(p, **kw) for p, kw in jobs]
    start = threading.Barrier(2)

    def work(i: int) -> np.ndarray:
        start.wait()  # both calls in flight together
        return circmesh.mesh(jobs[i][0], **jobs[i][1])

    for _ in range(2):
        with ThreadPoolExecutor(max_workers=2) as pool:
            results = list(pool.map(work, range(2)))
        for got, want in zip(results, sequential, strict=True):
            np.testing.assert_array_equal(got, want)


def test_other_python_threads_run_during_a_mesh():
    pts = torus(30_000, seed=7)
    ticks = 0
    done = threading.Event()

    def ticker() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    started = time.perf_counter()
    try:
        circmesh.mesh(pts, backend="cpu")
    finally:
        elapsed = time.perf_counter() - started
        done.set()
        t.join()
    # with the GIL held for the whole run the ticker would be stuck after at most one tick;
    # released, it ticks about once a millisecond (a quarter of that on a loaded machine)
    assert ticks > elapsed * 250, (ticks, elapsed)
