"""Tiled meshing of one file distributed on a Dask cluster.

    from distributed import Client, LocalCluster
    import circmesh.dask

    client = Client(LocalCluster(n_workers=4, threads_per_worker=1))
    summary = circmesh.dask.mesh_file("scan.ply", "mesh.ply", client, "/shared/run",
                                      tile_points=200_000)

The work is the steps of `circmesh mesh --tile-points N` (`circmesh.steps`), each a task that
reads and writes files in `run_dir`, a directory every worker must see (a local disk for a
LocalCluster, a shared file system for a cluster): plan (pass 1) -> spill (pass 2, halos,
the schedule) -> detect every tile (in parallel) -> finalise the tiles in order, each task
depending on exactly the detections it reads and on the tile before it -> write. The output
is byte-identical to the CLI's with the same tile options, whatever the number of workers
and the order tasks finish in. Every file is written atomically, so a worker that dies
mid-task leaves nothing another step reads, and Dask runs the task again elsewhere. Run it
again with the same `run_dir` to resume: steps whose files are there and valid return at
once. Finalisation is one chain: each tile's winding fragments and seams depend on all the
tiles finalised before it (see docs/ARCHITECTURE.md, "Run directory").

dask and distributed are needed only here (`pip install dask distributed`); `import
circmesh` does not import them.
"""

from __future__ import annotations

import os
import time
import uuid
from typing import Any

from . import steps

__all__ = ["mesh_file"]


def _timed(fn: Any, *args: Any, **options: Any) -> dict[str, Any]:
    t = time.perf_counter()
    out = dict(fn(*args, **options))
    out["step_seconds"] = time.perf_counter() - t
    return out


def _plan(input: str, run_dir: str, output: str, options: dict[str, Any]) -> dict[str, Any]:
    return _timed(steps.plan, input, run_dir, output, **options)


def _spill(input: str, run_dir: str, options: dict[str, Any], _plan: Any) -> dict[str, Any]:
    return _timed(steps.spill, input, run_dir, **options)


def _detect(run_dir: str, tile: int, options: dict[str, Any], _spill: Any) -> dict[str, Any]:
    return _timed(steps.detect, run_dir, tile, **options)


def _finalise(run_dir: str, tile: int, options: dict[str, Any], *_needs: Any) -> dict[str, Any]:
    return _timed(steps.finalise, run_dir, tile, **options)


def _write(
    input: str, output: str, run_dir: str, options: dict[str, Any], _last: Any
) -> dict[str, Any]:
    return _timed(steps.write, input, output, run_dir, **options)


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "circmesh.dask needs dask and distributed: pip install dask distributed"
        ) from e
    return distributed


def mesh_file(
    input: str | os.PathLike[str],
    output: str | os.PathLike[str],
    client: Any,
    run_dir: str | os.PathLike[str],
    *,
    threshold: float | None = None,
    max_hole: int = 20,
    keep_shadows: bool = False,
    tile_points: int | None = None,
    backend: str = "auto",
    threads: int | None = None,
    model: str | os.PathLike[str] | None = None,
    drop_invalid: bool = False,
    drop_outliers: bool = False,
    ascii: bool = False,
    progress: bool = False,
    retries: int = 1,
) -> dict[str, Any]:
    """Meshes `input` into `output` on the workers of `client` (a `distributed.Client`).

    `run_dir` holds the run's files (plan.json, points/, schedule.json, detect/, final/);
    it is created when missing, must be visible to every worker at the same path, and is
    kept afterwards (remove it when the output is all you need). Running again with the
    same `run_dir`, input and options resumes; another input or other options there are an
    OSError. The options are `circmesh.mesh_file`'s (`tile_points` defaults to 200000;
    `ascii` writes PLY/STL text); `threads` is per task. `progress=True` shows
    `distributed.progress` (a bar in a terminal, a widget in a notebook); the tasks appear
    on the dashboard (`client.dashboard_link`) as circmesh-plan, -spill, -detect, -finalise
    and -write. `retries`: times Dask reruns a task that raised (a dead worker's task is
    rerun anyway).

    Returns the write step's summary (points, tiles, triangles, the mesh checks) with
    `resumed_detections` and `resumed_finalisations` (how many were already in `run_dir`)
    `processes` (how many worker processes ran detections and finalisations) and
    `step_seconds` (plan, spill, write, and the sums over the tiles of detect and finalise:
    plan, spill, finalise and write are the serial part).
    Errors are the steps' (ValueError for options and file contents, OSError for files).
    """
    distributed = _distributed()
    # workers may run in other directories: absolute paths
    inp, out, run = (os.path.abspath(os.fspath(p)) for p in (input, output, run_dir))
    options: dict[str, Any] = {
        "threshold": threshold,
        "max_hole": max_hole,
        "keep_shadows": keep_shadows,
        "tile_points": tile_points,
        "backend": backend,
        "threads": threads,
        "model": None if model is None else os.path.abspath(os.fspath(model)),
        "drop_invalid": drop_invalid,
        "drop_outliers": drop_outliers,
        "ascii": ascii,
    }
    token = uuid.uuid4().hex[:8]

    def submit(name: str, fn: Any, *args: Any, priority: int = 0) -> Any:
        return client.submit(
            fn, *args, key=f"circmesh-{name}-{token}", pure=False, retries=retries,
            priority=priority,
        )

    plan = submit("plan", _plan, inp, run, out, options)
    spill = submit("spill", _spill, inp, run, options, plan)
    first = [plan, spill]
    if progress:
        distributed.progress(first)
    schedule = spill.result()
    tiles = schedule["tiles"]
    detect = [submit(f"detect-{t['tile']}", _detect, run, t["tile"], options, spill)
              for t in tiles]
    final: list[Any] = []
    for t in tiles:
        needs = [detect[j] for j in t["detections"]] + final[-1:]
        # the finalisation chain is the critical path: it goes before pending detections
        final.append(submit(f"finalise-{t['tile']}", _finalise, run, t["tile"], options, *needs,
                            priority=1))
    write = submit("write", _write, inp, out, run, options, final[-1], priority=2)
    rest = [*detect, *final, write]
    if progress:
        distributed.progress(rest)
    summary = dict(write.result())
    summary["resumed_detections"] = sum(1 for f in detect if f.result()["resumed"])
    summary["resumed_finalisations"] = sum(1 for f in final if f.result()["resumed"])
    summary["processes"] = len({f.result()["pid"] for f in [*detect, *final]})
    summary["step_seconds"] = {
        "plan": plan.result()["step_seconds"],
        "spill": schedule["step_seconds"],
        "detect": sum(f.result()["step_seconds"] for f in detect),
        "finalise": sum(f.result()["step_seconds"] for f in final),
        "write": summary["step_seconds"],
    }
    return summary
