import copy

import numpy as np

from circmesh_train.config import REPO_ROOT, load_config
from circmesh_train.data import generate
from circmesh_train.train import train


def test_smoke_training_lowers_loss(tmp_path):
    cfg = load_config(REPO_ROOT / "training" / "configs" / "smoke.toml")
    cfg = copy.deepcopy(cfg)
    cfg["data"]["out"] = str(tmp_path / "data")
    cfg["run_dir"] = str(tmp_path / "run")
    s = generate(cfg, workers=2, timeout=60, quiet=True)
    assert sum(v["variants"] for v in s["tasks"].values()) >= 4
    from circmesh_train.data import load_meshes
    from circmesh_train.dataset import MeshItem
    meshes = load_meshes(tmp_path / "data" / "train")
    val = [MeshItem(m["vertices"], m["faces"]) for m in meshes[:2]]
    out = train(cfg, fresh=True, quiet=True, val_items=val)
    assert out["steps"] == 50
    import csv
    with open(tmp_path / "run" / "train.csv") as fh:
        rows = list(csv.DictReader(fh))
    losses = [float(r["loss"]) for r in rows]
    assert np.mean(losses[-2:]) < 0.8 * np.mean(losses[:2]), losses
    v = out["validation"]
    assert 0.0 <= v["tri_recall"] <= 1.0 and v["upper_bound"] > 0.95
