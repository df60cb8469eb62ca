import copy
import csv

import numpy as np
import torch

from circmesh_train.config import REPO_ROOT, load_config
from circmesh_train.data import generate, load_meshes
from circmesh_train.dataset import MeshItem, make_patch_batch, to_torch
from circmesh_train.loss import circnet_loss
from circmesh_train.model import CircNet
from circmesh_train.train import model_config, seed_all, train


def test_smoke_training_lowers_loss(tmp_path):
    cfg = copy.deepcopy(load_config(REPO_ROOT / "training" / "configs" / "smoke.toml"))
    cfg["data"]["out"] = str(tmp_path / "data")
    cfg["run_dir"] = str(tmp_path / "run")
    s = generate(cfg, workers=2, timeout=60, quiet=True)
    assert sum(v["variants"] for v in s["tasks"].values()) >= 4
    meshes = load_meshes(tmp_path / "data" / "train")
    items = [MeshItem(m["vertices"], m["faces"]) for m in meshes]
    # a fixed, unaugmented batch to measure the loss before and after training
    fixed = to_torch(make_patch_batch(items[:4], np.random.default_rng(5), None, 64))
    seed_all(int(cfg["seed"]))
    init = CircNet(model_config(cfg))  # same seed and order as train(): the initial weights
    with torch.no_grad():
        lg, of = init(fixed["patch"])
        before, _ = circnet_loss(lg, of, fixed)
    out = train(cfg, fresh=True, quiet=True, val_items=items[:2])
    assert out["steps"] == 50
    with torch.no_grad():
        lg, of = out["model"](fixed["patch"])
        after, _ = circnet_loss(lg, of, fixed)
    assert float(after) < 0.8 * float(before), (float(before), float(after))
    with open(tmp_path / "run" / "train.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 50 // int(cfg["train"].get("log_every_steps", 10))
    v = out["validation"]
    assert 0.0 <= v["tri_recall"] <= 1.0 and v["upper_bound"] > 0.95
