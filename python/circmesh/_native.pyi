"""Type stubs of the extension module; the documented API is `circmesh` (__init__.py)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

def mesh(
    points: npt.NDArray[np.float32] | npt.NDArray[np.float64],
    *,
    threshold: float | None = None,
    max_hole: int = 20,
    keep_shadows: bool = False,
    tile_points: int | None = None,
    backend: str = "auto",
    threads: int | None = None,
    model: str | None = None,
    progress: bool = False,
    drop_invalid: bool = False,
    drop_outliers: bool = False,
) -> tuple[npt.NDArray[np.uint32], dict[str, Any]]: ...
def mesh_file(
    input: str,
    output: str,
    *,
    threshold: float | None = None,
    max_hole: int = 20,
    keep_shadows: bool = False,
    tile_points: int | None = None,
    stream: str | None = None,
    resume: bool = False,
    max_memory: str | None = None,
    backend: str = "auto",
    threads: int | None = None,
    model: str | None = None,
    progress: bool = False,
    drop_invalid: bool = False,
    drop_outliers: bool = False,
    attributes: str = "all",
) -> dict[str, Any]: ...
def evaluate(
    mesh: str | tuple[npt.NDArray[np.floating[Any]], npt.NDArray[np.uint32]],
    reference: str | tuple[npt.NDArray[np.floating[Any]], npt.NDArray[np.uint32]] | None = None,
    *,
    samples: int = 100_000,
) -> dict[str, Any]: ...
def info(path: str) -> dict[str, Any]: ...
def tile_plan(
    input: str, run_dir: str, output: str | None = None, **options: Any
) -> dict[str, Any]: ...
def tile_spill(input: str, run_dir: str, **options: Any) -> dict[str, Any]: ...
def tile_detect(run_dir: str, tile: int, **options: Any) -> dict[str, Any]: ...
def tile_finalise(run_dir: str, tile: int, **options: Any) -> dict[str, Any]: ...
def tile_write(input: str, output: str, run_dir: str, **options: Any) -> dict[str, Any]: ...
