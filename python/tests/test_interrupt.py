"""Ctrl-C (SIGINT) stops a run: mesh/mesh_file raise KeyboardInterrupt soon after the signal,
the work stops, and mesh_file leaves neither its output nor temporary files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import torus, write_xyz

CHILD = r"""
import signal, sys, time, numpy as np, circmesh
# a test run started in the background (`cmd &`) inherits SIGINT ignored, and Python then
# installs no handler: the child installs Python's own, as an interactive session has it
signal.signal(signal.SIGINT, signal.default_int_handler)
what, arg, out = sys.argv[1], sys.argv[2], sys.argv[3]
pts = np.load(arg) if what == "mesh" else None
print("started", flush=True)
t = time.perf_counter()
try:
    if what == "mesh":
        circmesh.mesh(pts, backend="cpu", tile_points=0)
    else:
        circmesh.mesh_file(arg, out, backend="cpu", tile_points=20_000)
except KeyboardInterrupt:
    print(f"interrupted after {time.perf_counter() - t:.2f}s", flush=True)
    raise
print("finished", flush=True)
"""


@pytest.fixture(scope="module")
def big_cloud(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """300k points: a run of many seconds, far longer than the wait for the interrupt."""
    d = tmp_path_factory.mktemp("big")
    pts = torus(300_000, seed=11)
    np_path = d / "big.npy"
    import numpy as np

    np.save(np_path, pts)
    return np_path, write_xyz(d / "big.xyz", pts)


@pytest.mark.parametrize("what", ["mesh", "mesh_file"])
def test_sigint_raises_keyboard_interrupt_and_stops_the_run(what, big_cloud, tmp_path):
    source = big_cloud[0] if what == "mesh" else big_cloud[1]
    out = tmp_path / "out.ply"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, what, str(source), str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )
    assert child.stdout is not None
    assert child.stdout.readline().strip() == "started"
    time.sleep(2.0)  # well into the run: reading, validation, detection
    sent = time.perf_counter()
    os.kill(child.pid, signal.SIGINT)
    try:
        stdout, stderr = child.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        child.kill()
        pytest.fail("the run went on after SIGINT")
    stopped = time.perf_counter() - sent
    assert "finished" not in stdout, "the run ended before the signal: use a larger cloud"
    assert "interrupted after" in stdout, (stdout, stderr)
    assert "KeyboardInterrupt" in stderr.splitlines()[-1]
    # Python re-raises SIGINT on an uncaught KeyboardInterrupt: killed by the signal
    assert child.returncode == -signal.SIGINT
    # checks between detection batches (in one piece) and tiles (20,000-point tiles): a
    # second or two on an idle machine; the bound leaves room for a loaded CI machine.
    # (Validation, halo planning and a tile's assembly run to their end before the check.)
    assert stopped < 30, f"{stopped:.1f}s from SIGINT to exit"
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "no output, no temporaries"
