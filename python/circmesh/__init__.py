"""circmesh: point cloud to triangle mesh by circumcenter detection (CircNet).

numpy in, numpy out. The mesh's vertices are exactly the input points, in input order, so
`mesh` returns only faces: an (M, 3) array of indices into the points you passed.

    import numpy as np, circmesh
    faces = circmesh.mesh(points)                 # points: (N, 3) float32/float64
    summary = circmesh.mesh_file("scan.ply", "mesh.ply")

Every call releases the GIL while Rust works (other Python threads go on; two meshes can run
at once from two threads) and Ctrl-C stops a run with KeyboardInterrupt. Errors are
ValueError (bad arrays, options or file contents) and OSError (files and directories) with
the CLI's one-line messages; RuntimeError when a GPU backend fails.

Open3D and trimesh are optional: `from_open3d`, `to_open3d`, `from_trimesh` and `to_trimesh`
import them only when called.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

# The Vulkan loader behind backend="auto"/"gpu" complains on stderr when XDG_RUNTIME_DIR is
# unset (containers, CI); set it as the CLI does, before the first adapter probe.
os.environ.setdefault("XDG_RUNTIME_DIR", tempfile.gettempdir())

from . import _native
from ._interop import from_open3d, from_trimesh, to_open3d, to_trimesh

__version__: str = _native.__version__
__all__ = [
    "evaluate",
    "from_open3d",
    "from_trimesh",
    "info",
    "mesh",
    "mesh_file",
    "to_open3d",
    "to_trimesh",
]

Backend = Literal["auto", "cpu", "gpu"]
PathLike = str | os.PathLike[str]


def _points_array(points: Any) -> np.ndarray:
    """Checks `points` and returns the array handed to Rust (the same object when it is one).

    Accepted: an (N, 3) array (or nested sequence) of float32 or float64, in any memory
    layout: C or Fortran order, slices such as `cloud[:, :3]` of a wider array, negative
    strides. Rust copies it once into float64 whatever the layout, so no layout costs an
    extra copy. Refused with ValueError: any other shape, integer, boolean, complex or object
    dtypes (integer coordinates are usually quantised, e.g. raw LAS values, and need their
    scale applied first: convert them yourself with `points * scale + offset` or
    `points.astype(np.float64)`). NaN/Inf and too few points are refused by the library's own
    validation (see `drop_invalid`).
    """
    arr = points if isinstance(points, np.ndarray) else np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array, got shape {arr.shape}")
    if arr.dtype not in (np.float32, np.float64):
        raise ValueError(
            f"points must be float32 or float64, got {arr.dtype} "
            "(integer coordinates: apply their scale, or use points.astype(np.float64))"
        )
    if not arr.dtype.isnative:
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


def _check_common(max_hole: int, tile_points: int | None, threads: int | None) -> None:
    if max_hole < 0:
        raise ValueError(f"max_hole: {max_hole} is not a hole size (edges, at least 0)")
    if tile_points is not None and tile_points < 0:
        raise ValueError(f"tile_points: {tile_points} is not a point count (0: in one piece)")
    if threads is not None and threads < 1:
        raise ValueError(f"threads: {threads} is not a thread count (at least 1)")


def mesh(
    points: Any,
    *,
    threshold: float | None = None,
    max_hole: int = 20,
    keep_shadows: bool = False,
    tile_points: int | None = None,
    backend: Backend = "auto",
    threads: int | None = None,
    model: PathLike | None = None,
    progress: bool = False,
    drop_invalid: bool = False,
    drop_outliers: bool = False,
    return_summary: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
    """Meshes a point cloud held in memory; returns the faces.

    Args:
        points: (N, 3) float32 or float64 array (any layout; see below). It is copied once,
            into the library's float64 cloud; the array itself is never modified.
        threshold: cell confidence threshold in (0, 1); None uses the model's default.
        max_hole: fill boundary loops of at most this many edges.
        keep_shadows: leave open the long holes of closed parts that no point samples
            (a scan's occlusion shadows; by default a part whose only long boundary loops
            are small beside it is closed, as `circmesh mesh` does without --keep-shadows).
        tile_points: None meshes like `circmesh mesh` does a file of these points: in one
            piece up to 200,000 points, above that in tiles of 200,000 (seams stitched, less
            memory). 0 always meshes in one piece, N > 0 in tiles of at most N points.
        backend: "auto" (a hardware GPU when one is present, else the CPU), "cpu" or "gpu"
            (any wgpu adapter, software ones included).
        threads: rayon worker threads for this call (default: all cores).
        model: an ONNX detector model exported by training/; None uses the shipped one.
        progress: draw the CLI's progress bars on stderr (when it is a terminal).
        drop_invalid: ignore points with NaN/Inf coordinates instead of refusing the cloud.
        drop_outliers: ignore far outliers instead of refusing the cloud.
        return_summary: also return the run's summary dict (counts of the CLI's summary
            line, stage seconds, tiling counters, and the line itself under "summary").

    Returns:
        faces: (M, 3) uint32 array of indices into `points` (the library's index type,
        handed over without a copy; `faces.astype(np.int64)` when you need signed indices),
        consistently wound, closed components facing outwards; the same faces, in the same
        order, as `circmesh mesh` writes for a file of the same points. With
        `return_summary=True`, `(faces, summary)`.

    Raises:
        ValueError: a wrong shape or dtype, NaN/Inf points, too few points, bad options.
        KeyboardInterrupt: Ctrl-C; the run stops at its next check (between detection
            batches and tiles) and nothing is kept.
    """
    arr = _points_array(points)
    _check_common(max_hole, tile_points, threads)
    faces, summary = _native.mesh(
        arr,
        threshold=threshold,
        max_hole=max_hole,
        keep_shadows=keep_shadows,
        tile_points=tile_points,
        backend=backend,
        threads=threads,
        model=None if model is None else os.fspath(model),
        progress=progress,
        drop_invalid=drop_invalid,
        drop_outliers=drop_outliers,
    )
    return (faces, summary) if return_summary else faces


def mesh_file(
    input: PathLike,
    output: PathLike,
    *,
    threshold: float | None = None,
    max_hole: int = 20,
    keep_shadows: bool = False,
    tile_points: int | None = None,
    stream: PathLike | None = None,
    resume: bool = False,
    max_memory: int | str | None = None,
    backend: Backend = "auto",
    threads: int | None = None,
    model: PathLike | None = None,
    progress: bool = False,
    drop_invalid: bool = False,
    drop_outliers: bool = False,
    attributes: str | Sequence[str] = "all",
) -> dict[str, Any]:
    """Meshes the cloud in `input` into `output`, exactly as `circmesh mesh INPUT -o OUTPUT`.

    Inputs: PLY (ASCII/binary), XYZ/TXT, OFF, OBJ, LAS/LAZ, PCD, each optionally .gz.
    Output: binary PLY (.ply or no extension) or OBJ (.obj), written atomically: on any
    error nothing is left at `output`. The options are the CLI's flags of the same names:
    `tile_points` as in `mesh` (files of more than 1,000,000 points are meshed out of core),
    `stream` a directory for each finalised tile, `resume` continues a killed streamed run,
    `max_memory` a byte count or a size such as "2G" that the run must stay within,
    `attributes` "all" (default), "none" or the names of the per-point attributes (colours,
    normals, intensity, ...) the output's vertices carry, in that order (a name the input
    lacks raises ValueError before any work; PLY keeps each with its type, OBJ the colours).

    Returns:
        the run's summary dict (see `mesh(..., return_summary=True)`).

    Raises:
        OSError: unreadable input, unwritable output or stream directory (FileNotFoundError
            and PermissionError where the system said so).
        ValueError: a malformed input, a cloud that cannot be meshed, bad options.
        KeyboardInterrupt: Ctrl-C; temporary files are removed and `output` is not written.
    """
    _check_common(max_hole, tile_points, threads)
    if stream is not None:
        stream = os.fspath(stream)
    return _native.mesh_file(
        os.fspath(input),
        os.fspath(output),
        threshold=threshold,
        max_hole=max_hole,
        keep_shadows=keep_shadows,
        tile_points=tile_points,
        stream=stream,
        resume=resume,
        max_memory=None if max_memory is None else str(max_memory),
        backend=backend,
        threads=threads,
        model=None if model is None else os.fspath(model),
        progress=progress,
        drop_invalid=drop_invalid,
        drop_outliers=drop_outliers,
        attributes=_attribute_names(attributes),
    )


def _attribute_names(attributes: str | Sequence[str]) -> str:
    """The `--attributes` value: "all", "none", or names joined by commas."""
    if isinstance(attributes, str):
        return attributes
    names = list(attributes)
    if not names or not all(isinstance(n, str) and n and "," not in n for n in names):
        raise ValueError(f"attributes: expected 'all', 'none' or attribute names, got {names!r}")
    return ",".join(names)


def _mesh_arg(m: Any, name: str) -> Any:
    """A mesh given as a path, or as (vertices, faces) arrays checked like `mesh`'s points."""
    if isinstance(m, (str, os.PathLike)):
        return os.fspath(m)
    try:
        vertices, faces = m
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a file path or a (vertices, faces) pair") from None
    vertices = _points_array(vertices)
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.dtype.kind not in "iu":
        raise ValueError(
            f"{name} faces must be an (M, 3) integer array, got {faces.dtype} {faces.shape}"
        )
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"{name} faces index outside the {len(vertices)} vertices")
    return vertices, np.ascontiguousarray(faces, dtype=np.uint32)


def evaluate(
    mesh: Any, reference: Any = None, *, samples: int = 100_000
) -> dict[str, Any]:
    """`circmesh eval`: compares `mesh` with a ground-truth `reference` mesh.

    Each mesh is a file path or a `(vertices, faces)` pair of arrays. With a reference, the
    dict is `circmesh eval --json`'s: samples, seed, cd1, cd2, f1, nc, ... (None where
    undefined, with the reason in "notes") and the mesh checks under "mesh"; without
    one, only the mesh checks (faces, boundary/non-manifold shares, components, ...).
    `samples` surface samples are drawn on each mesh (1 to 10,000,000).
    """
    ref = None if reference is None else _mesh_arg(reference, "reference")
    return _native.evaluate(_mesh_arg(mesh, "mesh"), ref, samples=samples)


def info(path: PathLike) -> dict[str, Any]:
    """`circmesh info`: format, point and face counts, bounding box, NaN/Inf points,
    duplicates, mean spacing, and why the cloud could not be meshed with default options
    ("problem"), plus the CLI's text under "summary". For an .onnx model: its summary."""
    return _native.info(os.fspath(path))
