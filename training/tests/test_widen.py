import pytest
import torch

from circmesh_train.model import CircNet, ModelConfig, macs_per_patch, widen


def _small():
    torch.manual_seed(3)
    m = CircNet(ModelConfig(point=[8, 8, 8], star_beta=4, global_=[16, 16], n_cells=720))
    for p in m.parameters():  # biases too, so a copy that drops them would show
        p.data.normal_(0, 0.3)
    return m


def test_widened_model_computes_what_the_small_one_computes():
    small = _small()
    big = widen(small, ModelConfig(point=[8, 12, 10], star_beta=6, global_=[24, 20], n_cells=720))
    x = torch.randn(5, 50, 3)
    with torch.no_grad():
        (l0, o0), (l1, o1) = small(x), big(x)
    assert big.n_params() > small.n_params()
    torch.testing.assert_close(l1, l0, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(o1, o0, rtol=1e-5, atol=1e-5)


def test_new_units_are_live():
    """The new units must learn: their outgoing weights get a gradient on the first step."""
    big = widen(_small(), ModelConfig(point=[8, 8, 8], star_beta=6, global_=[24, 16], n_cells=720))
    logits, _ = big(torch.randn(4, 50, 3))
    logits.square().sum().backward()
    assert big.glob[1].weight.grad[:, 16:].abs().sum() > 0  # from the new units of global[0]
    assert big.glob[0].weight.grad.abs().sum() > 0


def test_widen_refuses_to_narrow_or_change_the_contract():
    small = _small()
    with pytest.raises(ValueError, match="only widens"):
        widen(small, ModelConfig(point=[8, 8, 8], star_beta=2, global_=[16, 16], n_cells=720))
    with pytest.raises(ValueError, match="number of layers"):
        widen(small, ModelConfig(point=[8, 8], star_beta=4, global_=[16, 16], n_cells=720))
    with pytest.raises(ValueError, match="only the widths"):
        widen(small, ModelConfig(point=[8, 8, 8], star_beta=4, global_=[16, 16], n_cells=360))


def test_cost_per_patch_of_the_shipped_widths():
    v1 = ModelConfig(point=[32, 32, 32], star_beta=8, global_=[256, 256])
    # 50 x (99x32 + 2 x 32x32) + 50 x 32x256 + 50 x 256 + 2 x 256x256 + 256x720
    assert macs_per_patch(v1) == 260_800 + 409_600 + 12_800 + 131_072 + 184_320
    wide = ModelConfig(point=[32, 32, 32], star_beta=12, global_=[384, 384])
    assert macs_per_patch(wide) / macs_per_patch(v1) < 1.5
