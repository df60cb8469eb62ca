import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from circmesh_train.anchors import DEFAULT_GRID, AnchorGrid
from circmesh_train.export import build_onnx, model_metadata
from circmesh_train.geometry import normalise_shape
from circmesh_train.meshio import load_cgal_mesh
from circmesh_train.model import CircNet, ModelConfig
from circmesh_train.patches import build_patches

EXPECTED_OPS = (["MatMul", "Sin", "Cos", "Concat"] + ["MatMul", "Add", "Relu"] * 3
                + ["MatMul", "Add", "Relu", "Reshape", "Unsqueeze", "Mul", "ReduceSum", "Reshape"]
                + ["MatMul", "Add", "Relu"] * 2 + ["MatMul", "Add", "MatMul", "Add", "Reshape"])


@pytest.fixture(scope="module")
def real_patches():
    v, _ = load_cgal_mesh("fandisk")
    v = normalise_shape(v)
    q = np.random.default_rng(0).choice(v.shape[0], 64, replace=False)
    x, _idx, _scale, q = build_patches(v, q)
    return x.astype(np.float32)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = CircNet(ModelConfig(point=[16, 16, 16], star_beta=8, global_=[64, 64])).eval()
    with torch.no_grad():  # non-trivial biases so every term matters
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return m


def test_onnx_matches_torch(model, real_patches):
    meta = model_metadata(model.cfg)
    m = build_onnx(model, meta)
    sess = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    lo, of = sess.run(["logits", "offsets"], {"patch": real_patches})
    with torch.no_grad():
        tl, to = model(torch.from_numpy(real_patches))
    assert lo.shape == (64, 720) and of.shape == (64, 720, 2, 3)
    assert np.abs(lo - tl.numpy()).max() <= 1e-5
    assert np.abs(of - to.numpy()).max() <= 1e-5


def test_onnx_structure_and_metadata(model):
    meta = model_metadata(model.cfg, DEFAULT_GRID, 0.8)
    m = build_onnx(model, meta)
    assert [n.op_type for n in m.graph.node] == EXPECTED_OPS
    assert m.opset_import[0].version == 17
    inits = {i.name: onnx.numpy_helper.to_array(i) for i in m.graph.initializer}
    for name in ["pe.freq", "point.0.w", "point.0.b", "point.1.w", "point.1.b", "point.2.w", "point.2.b",
                 "star.w", "star.b", "global.0.w", "global.0.b", "global.1.w", "global.1.b",
                 "head.logit.w", "head.logit.b", "head.offset.w", "head.offset.b"]:
        assert name in inits, name
    assert inits["point.0.w"].shape == (99, 16)  # [in, out]
    assert np.array_equal(inits["point.0.w"], model.point[0].weight.detach().numpy().T)
    assert inits["pe.freq"][2, 2 * 16 + 15] == 2.0 ** 15 and inits["pe.freq"][0, 16] == 0
    assert list(inits["shape.star"]) == [0, 0, 16, 8] and list(inits["shape.offsets"]) == [0, 720, 2, 3]
    mm_inputs = [n.input[1] for n in m.graph.node if n.op_type in ("MatMul", "Add")]
    assert mm_inputs[0] == "pe.freq" and mm_inputs[-1] == "head.offset.b"
    got = json.loads({p.key: p.value for p in m.metadata_props}["circmesh.config"])
    assert AnchorGrid.from_metadata(got["anchors"]) == DEFAULT_GRID
    assert got["anchors"]["d_theta"] == DEFAULT_GRID.d_theta
    assert got["widths"] == {"point": [16, 16, 16], "star_beta": 8, "global": [64, 64]}
    assert got["k"] == 50 and got["eta0"] == 0.01 and got["pe_levels"] == 16 and got["s"] == 2
    assert got["threshold"] == 0.8 and got["decode"] == {"fit_tol": 0.2, "candidates": 6, "centre_tol": 0.8, "empty_margin": 0.02}


def test_forward_train_matches_forward(model, real_patches):
    x = torch.from_numpy(real_patches[:8])
    rows = torch.tensor([0, 3, 7, 7])
    cells = torch.tensor([5, 700, 0, 719])
    with torch.no_grad():
        l1, o1 = model(x)
        l2, o2 = model.forward_train(x, rows, cells)
    assert torch.allclose(l1, l2)
    assert torch.allclose(o1[rows, cells], o2, atol=1e-6)


def test_load_onnx_gives_back_the_exported_weights(model, real_patches, tmp_path):
    from circmesh_train.export import export, load_onnx
    path = tmp_path / "m.onnx"
    export(model, str(path), model_metadata(model.cfg))
    back, meta = load_onnx(str(path))
    assert back.cfg.widths() == model.cfg.widths() and meta["architecture"] == "circnet-star-v1"
    for (k, a), (k2, b) in zip(model.state_dict().items(), back.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    with torch.no_grad():
        la, oa = model(torch.from_numpy(real_patches))
        lb, ob = back(torch.from_numpy(real_patches))
    assert torch.equal(la, lb) and torch.equal(oa, ob)


def test_export_checkpoint_writes_the_weights_and_per_kind_validation(model, real_patches, tmp_path):
    from circmesh_train.export import load_onnx, read_metadata
    from circmesh_train.validate import export_checkpoint
    ck = tmp_path / "last.pt"
    torch.save({"model": model.state_dict(), "model_config": model.cfg.to_dict(), "step": 123,
                "elapsed": 600.0}, ck)
    res = {"remeshed": {"tri_recall": 0.8, "tri_precision": 0.9, "cell_recall": 0.9, "cell_precision": 0.6}}
    cfg = {"name": "v2", "seed": 0, "train": {"init_onnx": "models/circmesh-v1.onnx"}}
    out = export_checkpoint(str(ck), cfg, res, 0.8, str(tmp_path / "m.onnx"))
    meta = read_metadata(str(out))
    assert meta["training"]["steps"] == 123 and meta["training"]["train_minutes"] == 10.0
    assert meta["training"]["validation"]["remeshed"]["tri_recall"] == 0.8 and meta["threshold"] == 0.8
    back, _ = load_onnx(str(out))
    with torch.no_grad():
        assert torch.equal(back(torch.from_numpy(real_patches))[0], model.eval()(torch.from_numpy(real_patches))[0])
    with pytest.raises(ValueError, match="over 1000 bytes"):
        export_checkpoint(str(ck), cfg, res, 0.8, str(tmp_path / "big.onnx"), max_bytes=1000)
    assert not (tmp_path / "big.onnx").exists() and not (tmp_path / "big.onnx.tmp").exists()
