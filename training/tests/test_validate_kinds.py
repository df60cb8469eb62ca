import gpytoolbox as gpy
import numpy as np

from circmesh_train import labels, samplers
from circmesh_train.dataset import MeshItem
from circmesh_train.validate import ValSet, beats, derived_items, improves


def uniform_item(seed=0, n=1500):
    v, f = gpy.icosphere(3)
    rng = np.random.default_rng(seed)
    c = samplers.uniform(v, f, n, rng)
    return MeshItem(c.points, labels.restricted_delaunay(c.clean, v, f, rng), {"kind": "uniform"}, weld=False)


def test_derived_kinds_noise_and_outliers():
    it = uniform_item()
    (nz,) = derived_items([it], "noise")
    disp = nz.verts - it.verts
    assert abs(disp.std() / (0.2 * samplers.mean_spacing(it.verts)) - 1) < 0.05
    assert np.array_equal(nz.faces, it.faces)
    (ol,) = derived_items([it], "outliers")
    n_out = ol.verts.shape[0] - it.verts.shape[0]
    assert abs(n_out / ol.verts.shape[0] - 0.02) < 1e-3
    vs = ValSet([ol], 600)
    q = vs.batch["detail"][0]["query"]
    assert (q >= it.verts.shape[0]).any()  # outliers are validation queries too


def test_beats_needs_every_sampled_kind_better_and_remeshed_within_tolerance():
    ref = {"remeshed": {"tri_recall": 0.77, "tri_precision": 0.86},
           "uniform": {"tri_recall": 0.25, "tri_precision": 0.60}}
    good = {"remeshed": {"tri_recall": 0.765, "tri_precision": 0.855},
            "uniform": {"tri_recall": 0.5, "tri_precision": 0.7}}
    assert beats(good, ref) == (True, [])
    worse_remeshed = dict(good, remeshed={"tri_recall": 0.76, "tri_precision": 0.86})  # < 0.99 x 0.77
    ok, why = beats(worse_remeshed, ref)
    assert not ok and "remeshed tri_recall" in why[0]
    worse_uniform = dict(good, uniform={"tri_recall": 0.5, "tri_precision": 0.6})
    assert not beats(worse_uniform, ref)[0]
    assert not beats({"remeshed": good["remeshed"]}, ref)[0]


def test_improves_needs_a_higher_sum_and_no_kind_falling_back():
    prev = {"remeshed": {"tri_recall": 0.675, "tri_precision": 0.800},
            "uniform": {"tri_recall": 0.401, "tri_precision": 0.548}}
    better = {"remeshed": {"tri_recall": 0.690, "tri_precision": 0.805},
              "uniform": {"tri_recall": 0.395, "tri_precision": 0.550}}   # uniform recall -0.006: tolerated
    assert improves(better, prev) == (True, [])
    same = {k: dict(v) for k, v in prev.items()}
    ok, why = improves(same, prev)
    assert not ok and "sum of recall + precision" in why[0]
    traded = dict(better, uniform={"tri_recall": 0.380, "tri_precision": 0.600})  # recall -0.021
    ok, why = improves(traded, prev)
    assert not ok and why == ["uniform tri_recall 0.3800 < 0.4010 - 0.01"]
    assert not improves({"remeshed": better["remeshed"]}, prev)[0]


def test_mixed_pools_reads_sampled_kinds_and_normalises_shares(tmp_path, capsys):
    from circmesh_train.samples import label_and_save
    from circmesh_train.train import mixed_pools
    v, f = gpy.icosphere(3)
    rng = np.random.default_rng(1)
    (tmp_path / "train" / "uniform").mkdir(parents=True)
    for j in range(2):
        c = samplers.uniform(v, f, 800, rng)
        q = label_and_save(tmp_path / "train" / "uniform" / f"s{j}.npz", c, v, f, {"kind": "uniform"}, rng,
                           n_chamfer=500)
        assert q["closed_fan"] > 0.98
    remeshed = [MeshItem(v, f)]
    cfg = {"mix": {"remeshed": 0.6, "uniform": 0.2, "ramp": 0.2}, "samples": {"out": str(tmp_path)}}
    pools, shares = mixed_pools(cfg, remeshed)
    assert list(pools) == ["remeshed", "uniform"] and np.allclose(shares, [0.75, 0.25])
    assert "ramp" in capsys.readouterr().err  # a kind without clouds is reported and left out
    it = pools["uniform"][0]
    assert it.verts.shape[0] == 800 and it.meta["kind"] == "uniform" and it.has_faces.shape[0] == 800
    assert mixed_pools({}, remeshed) == ({}, None)
