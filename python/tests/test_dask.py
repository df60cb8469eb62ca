"""circmesh.dask.mesh_file on a LocalCluster of worker processes: the CLI's bytes with the
same tile options on a 100k-point cloud in small tiles, on two workers (one of them killed in
the middle of a detection, its record written to a temporary file but not yet renamed: no
step reads it, Dask reruns the task) and on one; a second run over the same run directory
resumes every step."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import circmesh
import circmesh.dask
import circmesh.steps
import numpy as np
import pytest
from conftest import run_cli, torus
from distributed import Client, LocalCluster

POINTS = 100_000
TILE_POINTS = 16_000
PAUSE_ENV = "CIRCMESH_TEST_PAUSE_BEFORE_PUBLISH"
OPTIONS = {"backend": "cpu", "tile_points": TILE_POINTS, "threads": 1}


def write_ply(path: Path, points: np.ndarray) -> Path:
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
        "property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    path.write_bytes(header.encode() + np.ascontiguousarray(points, dtype="<f8").tobytes())
    return path


@pytest.fixture(scope="module")
def cloud(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_ply(tmp_path_factory.mktemp("dask") / "torus.ply", torus(POINTS, seed=5))


@pytest.fixture(scope="module")
def cli_bytes(cloud: Path, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("dask-cli") / "cli.ply"
    r = run_cli("mesh", cloud, "-o", out, "--backend", "cpu", "-q", "--tile-points", TILE_POINTS)
    assert r.returncode == 0, r.stderr
    return out.read_bytes()


def cluster(n_workers: int, **env: str) -> LocalCluster:
    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        env=env,
    )


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL")
def test_two_workers_one_killed_write_the_clis_bytes_and_resume(cloud, cli_bytes, tmp_path):
    # the hook pauses the first detection that can create the marker (its folder exists)
    marker, out, run = tmp_path / "kill" / "paused", tmp_path / "mesh.ply", tmp_path / "run"
    marker.parent.mkdir()
    with cluster(2, **{PAUSE_ENV: str(marker)}) as c, Client(c) as client:
        result: dict[str, object] = {}

        def meshing() -> None:
            try:
                result["summary"] = circmesh.dask.mesh_file(
                    cloud, out, client, run, progress=True, **OPTIONS
                )
            except BaseException as e:  # noqa: BLE001 - reported by the main thread
                result["error"] = e

        t = threading.Thread(target=meshing)
        t.start()
        # the first detection to publish pauses with its record in a temporary file
        deadline = time.monotonic() + 240
        while not (marker.exists() and marker.read_text()) and time.monotonic() < deadline:
            time.sleep(0.05)
        pid = int(marker.read_text())
        assert pid != os.getpid()
        partial = list((run / "detect").glob(".circmesh-*.tmp"))
        assert partial, "the paused detection holds a temporary file"
        os.kill(pid, signal.SIGKILL)
        t.join(timeout=300)
        assert not t.is_alive()
        assert "error" not in result, result.get("error")
        assert out.read_bytes() == cli_bytes
        summary = result["summary"]
        assert isinstance(summary, dict)
        assert summary["points"] == POINTS and summary["tiles"] >= 5
        assert summary["resumed_detections"] == 0 and summary["resumed_finalisations"] == 0
        assert summary["inconsistent_edges"] == 0
        assert summary["processes"] >= 2, "more than one worker process ran steps"
        # the killed write stays a temporary file no step read; the record was written again
        assert all(p.exists() for p in partial)
        records = sorted(p.name for p in (run / "detect").glob("tile-*.bin"))
        assert len(records) == summary["tiles"]
        # every other file of the run directory is a step's
        names = {p.relative_to(run).parts[0] for p in run.rglob("*")}
        assert names == {"plan.json", "points", "schedule.json", "detect", "final", "sweep"}
        # each finalisation left the sweep state its successor continued from
        assert len(list((run / "sweep").glob("after-*.bin"))) == summary["tiles"]
        # again over the same run directory: every step resumed, the same bytes
        out.unlink()
        again = circmesh.dask.mesh_file(cloud, out, client, run, **OPTIONS)
        assert again["resumed_detections"] == again["tiles"] == summary["tiles"]
        assert again["resumed_finalisations"] == summary["tiles"]
        assert out.read_bytes() == cli_bytes
        # other options in that run directory are refused, before any work
        with pytest.raises(OSError, match="another input, model or options"):
            circmesh.dask.mesh_file(
                cloud, tmp_path / "o.ply", client, run, **{**OPTIONS, "max_hole": 5}
            )
        assert not (tmp_path / "o.ply").exists()


def test_one_worker_writes_the_same_bytes(cloud, cli_bytes, tmp_path):
    out = tmp_path / "mesh.ply"
    with cluster(1) as c, Client(c) as client:
        circmesh.dask.mesh_file(cloud, out, client, tmp_path / "run", **OPTIONS)
    assert out.read_bytes() == cli_bytes


def test_steps_map_errors_and_need_their_inputs(cloud, tmp_path):
    run = tmp_path / "run"
    with pytest.raises(OSError, match="no plan.json"):
        circmesh.steps.detect(run, 0, **OPTIONS)
    with pytest.raises(FileNotFoundError, match=r"nope\.ply"):
        circmesh.steps.plan(tmp_path / "nope.ply", run, **OPTIONS)
    with pytest.raises(ValueError, match="tile_points: 0"):
        circmesh.steps.plan(cloud, run, tile_points=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'stream'"):
        circmesh.steps.plan(cloud, run, stream="x")
    plan = circmesh.steps.plan(cloud, run, tmp_path / "o.ply", **OPTIONS)
    assert plan["points"] == POINTS and plan["tiles"] >= 5
    with pytest.raises(OSError, match="no schedule.json"):
        circmesh.steps.detect(run, 0, **OPTIONS)


def test_import_circmesh_does_not_import_dask():
    code = "import sys, circmesh; assert 'distributed' not in sys.modules; print('ok')"
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
