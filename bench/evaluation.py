"""The one mesh evaluation of the benchmarks: `circmesh eval --json`, flattened.

Used by bench/run.py (every method, every cloud) and bench/quality.py (circmesh vs AFSR). With a
reference the JSON holds the surface metrics (cd1, cd2, f1, nc, nr, ecd1, ef1) and the mesh
checks nested under "mesh"; without one only the mesh checks. Both come back as one flat dict.
"""

import json
import subprocess
from pathlib import Path


class EvalError(RuntimeError):
    """`circmesh eval` failed; the message is the tail of its stderr."""


def evaluate(circmesh: Path, mesh: Path, reference: Path | None = None, samples: int | None = None) -> dict:
    """Metrics of `mesh` (against `reference` when given) from the `circmesh` binary."""
    cmd = [str(circmesh), "eval", str(mesh), "--json"]
    if reference is not None:
        cmd += ["--reference", str(reference)]
    if samples is not None:
        cmd += ["--samples", str(samples)]
    res = subprocess.run(cmd, check=False, capture_output=True, text=True)
    if res.returncode != 0:
        raise EvalError(res.stderr.strip()[-600:] or f"exit status {res.returncode}")
    ev = json.loads(res.stdout)
    checks = ev.pop("mesh", None)
    if isinstance(checks, dict):
        ev.update(checks)
    return ev
