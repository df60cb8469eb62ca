"""circmesh.mesh on arrays: the CLI's faces, the layouts and dtypes accepted, the arrays and
options refused (ValueError with the CLI's one-line messages)."""

from __future__ import annotations

import subprocess
import sys

import circmesh
import numpy as np
import pytest
from conftest import KITTEN, cli_faces, read_obj_faces, run_cli, torus, write_xyz


def test_help_and_version():
    out = subprocess.run(
        [sys.executable, "-c", "import circmesh; help(circmesh.mesh)"],
        capture_output=True, text=True, check=True, env={"PAGER": "cat", "TERM": "dumb"},
    ).stdout
    assert "Meshes a point cloud held in memory" in out and "tile_points" in out
    assert circmesh.__version__ == "0.1.0"


def test_faces_equal_the_clis_on_the_same_cloud(kitten, kitten_cli_faces):
    faces, summary = circmesh.mesh(kitten, backend="cpu", return_summary=True)
    assert faces.dtype == np.uint32 and faces.shape[1] == 3 and faces.flags.c_contiguous
    assert len(faces) > 9_000
    np.testing.assert_array_equal(faces, kitten_cli_faces)
    assert summary["points"] == 5210 and summary["faces"] == len(faces)
    assert summary["tiled"] is False and summary["non_manifold_edges"] == 0
    assert summary["summary"].startswith("5210 points")
    assert set(summary["seconds"]) >= {"validate", "detect", "assemble"}


def test_layouts_and_float_widths_give_the_same_faces(kitten, kitten_cli_faces):
    assert not kitten.flags.c_contiguous  # a view of the (N, 6) table with normals
    for variant in (
        np.ascontiguousarray(kitten),  # C order float32
        np.asfortranarray(kitten),
        kitten.astype(np.float64),  # exact: float32 widens to the same values the CLI reads
        kitten[::-1][::-1],
        kitten.tolist(),  # nested lists become float64 arrays
    ):
        np.testing.assert_array_equal(circmesh.mesh(variant, backend="cpu"), kitten_cli_faces)


def test_input_array_is_left_untouched(kitten):
    pts = np.ascontiguousarray(kitten, dtype=np.float64)
    before = pts.copy()
    circmesh.mesh(pts, backend="cpu")
    np.testing.assert_array_equal(pts, before)


def test_tile_points_routes_like_the_cli(tmp_path):
    pts = torus(6_000, seed=3)
    xyz = write_xyz(tmp_path / "torus.xyz", pts)
    for flag in (None, 0, 2_000):
        args = () if flag is None else ("--tile-points", str(flag))
        faces, summary = circmesh.mesh(pts, tile_points=flag, backend="cpu", return_summary=True)
        assert summary["tiled"] is (flag == 2_000)
        np.testing.assert_array_equal(faces, cli_faces(xyz, tmp_path, *args), err_msg=str(flag))


def test_options_reach_the_library(kitten, tmp_path):
    holes0 = circmesh.mesh(kitten, max_hole=0, backend="cpu", return_summary=True)[1]
    assert holes0["filled_holes"] == 0
    strict = circmesh.mesh(kitten, threshold=0.95, backend="cpu")
    out = tmp_path / "strict.obj"

    r = run_cli("mesh", KITTEN, "-o", out, "--backend", "cpu", "-q", "--threshold", "0.95")
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(strict, read_obj_faces(out))
    one_thread = circmesh.mesh(kitten, threads=1, backend="cpu")
    np.testing.assert_array_equal(one_thread, circmesh.mesh(kitten, backend="cpu"))


def _boundary_edges(faces: np.ndarray) -> int:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    return int((count == 1).sum())


def test_keep_shadows_matches_the_cli(tmp_path):
    """A sphere with an unsampled cap (a scanner's shadow): closed by default, open with
    keep_shadows=True, the same faces as the CLI either way."""
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(9_000, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    pts = pts[pts[:, 2] < np.cos(np.radians(25))][:4_000]
    xyz = write_xyz(tmp_path / "shadowed.xyz", pts)
    closed = circmesh.mesh(pts, backend="cpu")
    kept = circmesh.mesh(pts, keep_shadows=True, backend="cpu")
    assert _boundary_edges(kept) > _boundary_edges(closed) + 20
    np.testing.assert_array_equal(closed, cli_faces(xyz, tmp_path))
    np.testing.assert_array_equal(kept, cli_faces(xyz, tmp_path, "--keep-shadows"))


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((10, 2)), r"points must be an \(N, 3\) array, got shape \(10, 2\)"),
        (np.zeros((4, 3, 1)), r"got shape \(4, 3, 1\)"),
        (np.zeros(30), r"got shape \(30,\)"),
        (np.zeros((100, 3), dtype=np.int32), "points must be float32 or float64, got int32"),
        (np.zeros((100, 3), dtype=np.int64), "got int64"),
        (np.zeros((100, 3), dtype=bool), "got bool"),
        (np.zeros((100, 3), dtype=np.float16), "got float16"),
        (torus(5), r"needs at least K\+1 = \d+ distinct points, got 5"),
        (np.zeros((0, 3)), r"got 0"),
        (np.zeros((50, 3)), "all 50 points are identical"),
    ],
)
def test_bad_arrays_are_value_errors(points, message):
    with pytest.raises(ValueError, match=message):
        circmesh.mesh(points, backend="cpu")


def test_nan_is_refused_with_the_clis_line_and_the_keyword_that_helps(kitten, tmp_path):
    pts = kitten.astype(np.float64)
    pts[[7, 99]] = np.nan
    with pytest.raises(ValueError) as e:
        circmesh.mesh(pts, backend="cpu")
    msg = str(e.value)
    assert "\n" not in msg and "drop_invalid=True ignores them" in msg
    # the CLI's line for the same cloud names its flag instead

    xyz = write_xyz(tmp_path / "nan.xyz", pts)
    r = run_cli("mesh", xyz, "-o", tmp_path / "o.ply", "--backend", "cpu")
    assert r.returncode == 1
    cli_line = r.stderr.strip().removeprefix("circmesh: error: ")
    assert cli_line.replace("--drop-invalid", "drop_invalid=True") == msg, (cli_line, msg)
    faces = circmesh.mesh(pts, drop_invalid=True, backend="cpu")
    assert len(faces) > 9_000 and not np.isin([7, 99], faces).any()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"threshold": 1.5}, r"threshold: 1.5 is not in \(0, 1\)"),
        ({"threshold": 0.0}, r"threshold: 0 is not in \(0, 1\)"),
        ({"backend": "cuda"}, "backend: 'cuda' is not one of 'auto', 'cpu', 'gpu'"),
        ({"threads": 0}, "threads: 0 is not a thread count"),
        ({"max_hole": -1}, "max_hole: -1"),
        ({"tile_points": -5}, "tile_points: -5"),
    ],
)
def test_bad_options_are_value_errors(kitten, kwargs, message):
    with pytest.raises(ValueError, match=message):
        circmesh.mesh(kitten, **kwargs)


def test_missing_model_is_an_os_error(kitten, tmp_path):
    with pytest.raises(FileNotFoundError, match="model file .*missing.onnx"):
        circmesh.mesh(kitten, model=tmp_path / "missing.onnx")
