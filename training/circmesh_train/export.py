"""Hand-built ONNX export (docs/model-contract.md: exact node list, initializer names, opset 17).

python -m circmesh_train.export --checkpoint runs/v1/last.pt --out models/circmesh-v1.onnx
python -m circmesh_train.export --random --seed 0 --point 8 8 8 --beta 4 --global 16 16 \
    --out tests/data/random-model.onnx
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

from .anchors import DEFAULT_GRID, AnchorGrid
from .decode import DEFAULT_RULE
from .model import ARCHITECTURE, CircNet, ModelConfig

FORMAT_VERSION = 2
FRAME = "pca-nn-v1"  # canonical patch frame of docs/model-contract.md
OPSET = 17


def model_metadata(cfg: ModelConfig, grid: AnchorGrid = DEFAULT_GRID, threshold: float = 0.8,
                   eta0: float = 0.01, training: dict | None = None) -> dict:
    # fit_tol: the tolerance of the first decoding rule, kept so that older importers still load
    # the file; the decoding reads the empty-circumsphere rule's fields (docs/model-contract.md).
    return {
        "format_version": FORMAT_VERSION, "architecture": ARCHITECTURE,
        "k": cfg.k, "eta0": eta0, "frame": FRAME, "pe_levels": cfg.pe_levels, "s": cfg.s,
        "anchors": grid.to_metadata(),
        "widths": cfg.widths(),
        "threshold": threshold, "decode": {"fit_tol": 0.2, **DEFAULT_RULE},
        "training": training or {},
    }


def _lin(name: str, lin: torch.nn.Linear):
    w = lin.weight.detach().cpu().numpy().astype(np.float32).T.copy()  # [in, out]
    b = lin.bias.detach().cpu().numpy().astype(np.float32).copy()
    return [numpy_helper.from_array(w, f"{name}.w"), numpy_helper.from_array(b, f"{name}.b")]


def build_onnx(model: CircNet, metadata: dict) -> onnx.ModelProto:
    cfg = model.cfg
    if len(cfg.point) != 3 or len(cfg.global_) != 2:
        raise ValueError("the contract fixes 3 point layers and 2 global layers")
    if model.head_logit.out_features != metadata["anchors"]["n_rho"] * metadata["anchors"]["n_theta"] \
            * metadata["anchors"]["n_phi"]:
        raise ValueError("head width does not match the anchor grid")
    ch, beta, t, s = cfg.point[-1], cfg.star_beta, cfg.n_cells, cfg.s
    inits = [numpy_helper.from_array(model.freq.detach().cpu().numpy().astype(np.float32), "pe.freq")]
    for i, lin in enumerate(model.point):
        inits += _lin(f"point.{i}", lin)
    inits += _lin("star", model.star)
    for i, lin in enumerate(model.glob):
        inits += _lin(f"global.{i}", lin)
    inits += _lin("head.logit", model.head_logit)
    inits += _lin("head.offset", model.head_offset)
    i64 = np.int64
    inits += [
        numpy_helper.from_array(np.array([0, 0, ch, beta], i64), "shape.star"),
        numpy_helper.from_array(np.array([3], i64), "axes.last"),
        numpy_helper.from_array(np.array([1], i64), "axes.k"),
        numpy_helper.from_array(np.array([0, -1], i64), "shape.flat"),
        numpy_helper.from_array(np.array([0, t, s, 3], i64), "shape.offsets"),
    ]
    n = helper.make_node
    nodes = [
        n("MatMul", ["patch", "pe.freq"], ["pe.xf"], name="pe.matmul"),
        n("Sin", ["pe.xf"], ["pe.sin"], name="pe.sin"),
        n("Cos", ["pe.xf"], ["pe.cos"], name="pe.cos"),
        n("Concat", ["patch", "pe.sin", "pe.cos"], ["pe.out"], axis=-1, name="pe.concat"),
    ]
    cur = "pe.out"
    for i in range(3):
        nodes += [
            n("MatMul", [cur, f"point.{i}.w"], [f"point.{i}.mm"], name=f"point.{i}.matmul"),
            n("Add", [f"point.{i}.mm", f"point.{i}.b"], [f"point.{i}.add"], name=f"point.{i}.add"),
            n("Relu", [f"point.{i}.add"], [f"point.{i}.out"], name=f"point.{i}.relu"),
        ]
        cur = f"point.{i}.out"
    h = cur
    nodes += [
        n("MatMul", [h, "star.w"], ["star.mm"], name="star.matmul"),
        n("Add", ["star.mm", "star.b"], ["star.add"], name="star.add"),
        n("Relu", ["star.add"], ["star.g"], name="star.relu"),
        n("Reshape", ["star.g", "shape.star"], ["star.g4"], name="star.reshape"),
        n("Unsqueeze", [h, "axes.last"], ["star.h4"], name="star.unsqueeze"),
        n("Mul", ["star.g4", "star.h4"], ["star.prod"], name="star.mul"),
        n("ReduceSum", ["star.prod", "axes.k"], ["star.sum"], keepdims=0, name="star.reducesum"),
        n("Reshape", ["star.sum", "shape.flat"], ["star.out"], name="star.flatten"),
    ]
    cur = "star.out"
    for i in range(2):
        nodes += [
            n("MatMul", [cur, f"global.{i}.w"], [f"global.{i}.mm"], name=f"global.{i}.matmul"),
            n("Add", [f"global.{i}.mm", f"global.{i}.b"], [f"global.{i}.add"], name=f"global.{i}.add"),
            n("Relu", [f"global.{i}.add"], [f"global.{i}.out"], name=f"global.{i}.relu"),
        ]
        cur = f"global.{i}.out"
    nodes += [
        n("MatMul", [cur, "head.logit.w"], ["head.logit.mm"], name="head.logit.matmul"),
        n("Add", ["head.logit.mm", "head.logit.b"], ["logits"], name="head.logit.add"),
        n("MatMul", [cur, "head.offset.w"], ["head.offset.mm"], name="head.offset.matmul"),
        n("Add", ["head.offset.mm", "head.offset.b"], ["head.offset.add"], name="head.offset.add"),
        n("Reshape", ["head.offset.add", "shape.offsets"], ["offsets"], name="head.offset.reshape"),
    ]
    inp = helper.make_tensor_value_info("patch", TensorProto.FLOAT, ["batch", cfg.k, 3])
    outs = [helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["batch", t]),
            helper.make_tensor_value_info("offsets", TensorProto.FLOAT, ["batch", t, s, 3])]
    graph = helper.make_graph(nodes, "circnet", [inp], outs, initializer=inits)
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                          producer_name="circmesh_train", producer_version="0.1.0")
    m.ir_version = 8
    helper.set_model_props(m, {"circmesh.config": json.dumps(metadata, sort_keys=False)})
    onnx.checker.check_model(m)
    return m


def export(model: CircNet, path: str, metadata: dict) -> onnx.ModelProto:
    m = build_onnx(model, metadata)
    onnx.save_model(m, path)
    return m


def read_metadata(path: str) -> dict:
    m = onnx.load(path, load_external_data=False)
    for p in m.metadata_props:
        if p.key == "circmesh.config":
            return json.loads(p.value)
    raise KeyError(f"{path} has no circmesh.config metadata")


def load_onnx(path: str) -> tuple[CircNet, dict]:
    """The CircNet whose weights are the initializers of an exported model (the inverse of
    build_onnx; Linear weights are stored transposed), and the model's metadata."""
    meta = read_metadata(path)
    if meta.get("architecture") != ARCHITECTURE:
        raise ValueError(f"{path}: architecture {meta.get('architecture')!r}, expected {ARCHITECTURE}")
    w = meta["widths"]
    cfg = ModelConfig(point=list(w["point"]), star_beta=int(w["star_beta"]), global_=list(w["global"]),
                      k=int(meta["k"]), pe_levels=int(meta["pe_levels"]), s=int(meta["s"]),
                      n_cells=AnchorGrid.from_metadata(meta["anchors"]).n_cells)
    model = CircNet(cfg)
    inits = {i.name: numpy_helper.to_array(i) for i in onnx.load(path).graph.initializer}
    lins = [(f"point.{i}", lin) for i, lin in enumerate(model.point)] + [("star", model.star)] + \
        [(f"global.{i}", lin) for i, lin in enumerate(model.glob)] + \
        [("head.logit", model.head_logit), ("head.offset", model.head_offset)]
    with torch.no_grad():
        for name, lin in lins:
            wt, b = inits[f"{name}.w"], inits[f"{name}.b"]
            if tuple(wt.shape) != (lin.in_features, lin.out_features):
                raise ValueError(f"{path}: {name}.w has shape {wt.shape}, expected "
                                 f"{(lin.in_features, lin.out_features)}")
            lin.weight.copy_(torch.from_numpy(wt.T.copy()))
            lin.bias.copy_(torch.from_numpy(b.copy()))
        if not np.array_equal(inits["pe.freq"], model.freq.numpy()):
            raise ValueError(f"{path}: positional-encoding frequencies differ from pe_matrix")
    return model.eval(), meta


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", help="training checkpoint (.pt) to export")
    ap.add_argument("--random", action="store_true", help="export a randomly initialised model")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--point", type=int, nargs=3, default=[32, 32, 32])
    ap.add_argument("--beta", type=int, default=16)
    ap.add_argument("--global", dest="glob", type=int, nargs=2, default=[512, 512])
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    if a.random == bool(a.checkpoint):
        ap.error("give exactly one of --checkpoint or --random")
    if a.random:
        torch.manual_seed(a.seed)
        cfg = ModelConfig(point=list(a.point), star_beta=a.beta, global_=list(a.glob))
        model = CircNet(cfg)
        meta = model_metadata(cfg, training={"note": f"randomly initialised, torch seed {a.seed}, untrained"})
    else:
        ck = torch.load(a.checkpoint, map_location="cpu", weights_only=False)
        cfg = ModelConfig.from_dict(ck["model_config"])
        model = CircNet(cfg)
        model.load_state_dict(ck["model"])
        meta = ck.get("metadata") or model_metadata(cfg)
    export(model.eval(), a.out, meta)
    print(f"wrote {a.out} ({model.n_params()} parameters)")


if __name__ == "__main__":
    main()
