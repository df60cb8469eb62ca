"""circmesh.mesh_file, evaluate and info: the CLI's outputs and dicts, OSError for files."""

from __future__ import annotations

import json

import circmesh
import numpy as np
import pytest
from conftest import KITTEN, read_obj_faces, run_cli


def test_mesh_file_writes_the_clis_mesh(tmp_path, kitten_cli_faces):
    out = tmp_path / "kitten.obj"
    summary = circmesh.mesh_file(KITTEN, out, backend="cpu")
    np.testing.assert_array_equal(read_obj_faces(out), kitten_cli_faces)
    assert summary["faces"] == len(kitten_cli_faces) and summary["tiled"] is False
    # tiles read from the file in two passes, streamed tiles, like --tile-points / --stream
    stream = tmp_path / "tiles"
    tiled = circmesh.mesh_file(KITTEN, tmp_path / "t.ply", tile_points=2_000, stream=stream)
    assert tiled["tiled"] is True and tiled["tiles"] >= 3
    assert (stream / "manifest.json").exists()
    r = run_cli("mesh", KITTEN, "-o", tmp_path / "c.obj", "-q", "--tile-points", "2000")
    assert r.returncode == 0, r.stderr
    t2 = tmp_path / "t.obj"
    circmesh.mesh_file(KITTEN, t2, tile_points=2_000, backend="cpu")
    np.testing.assert_array_equal(read_obj_faces(t2), read_obj_faces(tmp_path / "c.obj"))


def test_mesh_file_errors_are_os_errors_and_leave_nothing(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"cannot read .*nope\.ply"):
        circmesh.mesh_file(tmp_path / "nope.ply", tmp_path / "o.ply")
    with pytest.raises(FileNotFoundError, match=r"output directory .*missing does not exist"):
        circmesh.mesh_file(KITTEN, tmp_path / "missing" / "o.ply")
    with pytest.raises(OSError, match="is a directory"):
        circmesh.mesh_file(KITTEN, tmp_path)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    with pytest.raises(ValueError, match=r"bad\.ply"):
        circmesh.mesh_file(bad, tmp_path / "o.ply")
    with pytest.raises(ValueError, match="max_memory: 'lots' is not a size"):
        circmesh.mesh_file(KITTEN, tmp_path / "o.ply", max_memory="lots")
    with pytest.raises(ValueError, match="resume=True needs stream=DIR"):
        circmesh.mesh_file(KITTEN, tmp_path / "o.ply", resume=True)
    with pytest.raises(ValueError, match="more than the 1 MB budget; raise max_memory"):
        circmesh.mesh_file(KITTEN, tmp_path / "o.ply", tile_points=0, max_memory="1M")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.ply"]


def test_evaluate_matches_circmesh_eval(tmp_path, kitten):
    out = tmp_path / "k.ply"
    circmesh.mesh_file(KITTEN, out, backend="cpu")
    faces = circmesh.mesh(kitten, backend="cpu")
    r = run_cli("eval", out, "--json")
    assert r.returncode == 0, r.stderr
    checks = json.loads(r.stdout)
    assert circmesh.evaluate(out) == checks
    assert circmesh.evaluate((kitten, faces)) == checks
    # against a reference: the mesh against itself is perfect
    ref = circmesh.evaluate((kitten, faces), out, samples=20_000)
    r = run_cli("eval", out, "--reference", out, "--json", "--samples", "20000")
    assert ref == json.loads(r.stdout)
    assert ref["samples"] == 20_000 and ref["f1"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="samples: 0 is not in"):
        circmesh.evaluate(out, samples=0)
    with pytest.raises(ValueError, match="faces index outside the 5210 vertices"):
        circmesh.evaluate((kitten, faces + 10_000))
    with pytest.raises(FileNotFoundError):
        circmesh.evaluate(tmp_path / "none.ply")


def test_info_is_the_clis(tmp_path):
    i = circmesh.info(KITTEN)
    assert i["points"] == 5210 and i["faces"] is None and i["problem"] is None
    assert i["format"].startswith("PLY") and i["non_finite"] == 0
    assert len(i["bbox_min"]) == 3 and i["mean_spacing"] > 0
    r = run_cli("info", KITTEN)
    assert i["summary"] == r.stdout.strip()
    with pytest.raises(FileNotFoundError):
        circmesh.info(tmp_path / "none.xyz")


def _ply_header(path):
    with open(path, "rb") as f:
        head = f.read(2048)
    return head[: head.index(b"end_header")].decode().splitlines()


def test_mesh_file_attributes_are_the_clis(tmp_path):
    # kitten.ply has float normals: written on the vertices by default, as the CLI does
    out = tmp_path / "all.ply"
    circmesh.mesh_file(KITTEN, out, backend="cpu")
    assert "property float nx" in _ply_header(out)
    cli = tmp_path / "cli.ply"
    r = run_cli("mesh", KITTEN, "-o", cli, "-q", "--backend", "cpu")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == cli.read_bytes()
    picked = tmp_path / "picked.ply"
    circmesh.mesh_file(KITTEN, picked, backend="cpu", attributes=["nz", "nx"])
    props = [ln for ln in _ply_header(picked) if ln.startswith("property float n")]
    assert props == ["property float nz", "property float nx"]
    circmesh.mesh_file(KITTEN, picked, backend="cpu", attributes="none")
    assert not any(" nx" in ln for ln in _ply_header(picked))
    never = tmp_path / "never.ply"
    with pytest.raises(ValueError, match=r"no attribute 'red'.*'nx'"):
        circmesh.mesh_file(KITTEN, never, attributes=["red"])
    with pytest.raises(ValueError, match="attributes"):
        circmesh.mesh_file(KITTEN, never, attributes=[])
    assert not never.exists()
