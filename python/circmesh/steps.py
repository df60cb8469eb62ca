"""The steps of a tiled run over one run directory, callable from any process that sees it.

`circmesh.dask.mesh_file` runs them as a Dask task graph; they need nothing of Dask, so a
batch scheduler (an array job per step kind) can run them too. In order:

    plan(input, run_dir, output)   pass 1 -> plan.json
    spill(input, run_dir)          pass 2 -> points/, halos -> schedule.json; returns it
    detect(run_dir, tile)          -> detect/tile-N.bin            (any order, in parallel)
    finalise(run_dir, tile)        -> final/tile-N.bin             (tile order: see below)
    write(input, output, run_dir)  the output mesh

The schedule lists, per tile, the detections its finalisation reads ("detections") and the
tile it follows ("finalise_after"): finalisations are one chain, as each one reads the
winding fragments and seams of every tile finalised before it. Every step takes the same
keyword options as `circmesh.mesh_file` (threshold, max_hole, keep_shadows, tile_points, backend,
threads, model, drop_invalid, drop_outliers, plus ascii for the output), and every step of
one run must get the same ones (checked: the plan records a key of the input, model and
options). Every file is written atomically; a step whose output is there and valid returns
at once with "resumed": True. Errors: ValueError (options, file contents), OSError (files,
a run directory of another run, a step whose inputs are missing).
"""

from __future__ import annotations

import os
from typing import Any

from . import _native

__all__ = ["detect", "finalise", "plan", "spill", "write"]

StrPath = str | os.PathLike[str]


def plan(
    input: StrPath, run_dir: StrPath, output: StrPath | None = None, **options: Any
) -> dict[str, Any]:
    """Pass 1 over `input` into `run_dir/plan.json` (created; kept when it is already this
    run's). `output` is checked first, before any work. Returns tiles, points, usable_max
    and the run key."""
    out = None if output is None else os.fspath(output)
    return _native.tile_plan(os.fspath(input), os.fspath(run_dir), out, **options)


def spill(input: StrPath, run_dir: StrPath, **options: Any) -> dict[str, Any]:
    """Pass 2: every tile's points into `run_dir/points/` (published whole), then the
    halos and `run_dir/schedule.json`. Returns the schedule: "tiles", a list with per tile
    "tile", "halo_cells", "spill_reads", "detections", "finalise_after", "fixed" and
    "detected_before"; and "resumed"."""
    return _native.tile_spill(os.fspath(input), os.fspath(run_dir), **options)


def detect(run_dir: StrPath, tile: int, **options: Any) -> dict[str, Any]:
    """Detects tile `tile` into `run_dir/detect/tile-N.bin`. Returns tile, candidates,
    owned (usable points of the tile), resumed, seconds and pid (the process that ran it)."""
    return _native.tile_detect(os.fspath(run_dir), tile, **options)


def finalise(run_dir: StrPath, tile: int, **options: Any) -> dict[str, Any]:
    """Finalises tile `tile` into `run_dir/final/tile-N.bin`; needs the detections the
    schedule lists for it and the final records of every earlier tile. Returns tile, faces,
    resumed, seconds and pid."""
    return _native.tile_finalise(os.fspath(run_dir), tile, **options)


def write(input: StrPath, output: StrPath, run_dir: StrPath, **options: Any) -> dict[str, Any]:
    """Writes `output` (format by extension, atomically) from every tile's final record, the
    spill files (the seam pass reads back the points around the loops that run through
    several tiles) and a pass over `input`: the bytes `circmesh mesh --tile-points N` writes. Returns points,
    tiles, triangles, the mesh checks (boundary_edges, non_manifold_edges,
    non_manifold_vertices, inconsistent_edges, components) and seconds."""
    return _native.tile_write(os.fspath(input), os.fspath(output), os.fspath(run_dir), **options)
