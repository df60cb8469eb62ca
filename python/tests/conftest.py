"""Shared fixtures: the repository, the `circmesh` CLI binary (CIRCMESH_BIN, else the debug
build `cargo test` leaves), and clouds with the CLI's view of them."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
KITTEN = ROOT / "examples" / "kitten.ply"


def cli_binary() -> Path:
    path = Path(os.environ.get("CIRCMESH_BIN", ROOT / "target" / "debug" / "circmesh"))
    if not path.exists():
        pytest.fail(f"{path} missing: build the CLI first (cargo build) or set CIRCMESH_BIN")
    return path


def run_cli(*args: str | os.PathLike[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(cli_binary()), *map(str, args)], capture_output=True, text=True, check=False
    )


def read_obj_faces(path: Path) -> np.ndarray:
    """The faces of an OBJ file circmesh wrote ("f a b c", 1-based), as 0-based uint32."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("f ")]
    return np.array(rows, dtype=np.int64).reshape(-1, 3).astype(np.uint32) - 1


def cli_faces(cloud: Path, out_dir: Path, *flags: str) -> np.ndarray:
    """The faces `circmesh mesh` writes for `cloud` (CPU backend, like the tests' calls)."""
    out = out_dir / f"{cloud.stem}-cli.obj"
    r = run_cli("mesh", cloud, "-o", out, "--backend", "cpu", "-q", *flags)
    assert r.returncode == 0, r.stderr
    return read_obj_faces(out)


def read_kitten() -> np.ndarray:
    """examples/kitten.ply's x, y, z: float32 columns of a (N, 6) array with normals, i.e. a
    non-contiguous (N, 3) float32 view, read without circmesh."""
    data = KITTEN.read_bytes()
    body = data[data.index(b"end_header\n") + len(b"end_header\n") :]
    table = np.frombuffer(body, dtype="<f4").reshape(-1, 6)
    assert table.shape[0] == 5210
    return table[:, :3]


def torus(n: int, seed: int = 0) -> np.ndarray:
    """`n` points drawn uniformly by area on a torus (R = 1, r = 0.35), float64."""
    rng = np.random.default_rng(seed)
    big, small = 1.0, 0.35
    out = np.empty((0, 3))
    while len(out) < n:
        u, v, w = rng.random((3, 2 * n))
        theta, phi = 2 * np.pi * u, 2 * np.pi * v
        # rejection sampling: the area element grows with the distance from the axis
        keep = w < (big + small * np.cos(phi)) / (big + small)
        theta, phi = theta[keep], phi[keep]
        ring = big + small * np.cos(phi)
        pts = np.stack([ring * np.cos(theta), ring * np.sin(theta), small * np.sin(phi)], axis=1)
        out = np.concatenate([out, pts])
    return out[:n]


def write_xyz(path: Path, points: np.ndarray) -> Path:
    """XYZ text that reads back to exactly these float64 values (17 significant digits)."""
    np.savetxt(path, points, fmt="%.17g")
    return path


@pytest.fixture(scope="session")
def kitten() -> np.ndarray:
    return read_kitten()


@pytest.fixture(scope="session")
def kitten_cli_faces(tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    return cli_faces(KITTEN, tmp_path_factory.mktemp("cli"))
