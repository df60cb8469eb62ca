import torch

from circmesh_train.loss import circnet_loss, hard_negative_mask, offset_assignment_loss


def test_hard_negative_cap():
    torch.manual_seed(0)
    logits = torch.randn(8, 720)
    occ = torch.zeros(8, 720)
    occ[torch.arange(8), torch.arange(8) * 3] = 1
    neg = occ < 0.5
    m = hard_negative_mask(logits, neg, 20 * 8)
    assert int(m.sum()) == 160
    assert not bool((m & ~neg).any())
    # they are the hardest (highest-logit) negatives over the whole batch
    thr = logits[m].min()
    assert bool((logits[neg & ~m] <= thr).all())
    batch = {"occ": occ, "ignore": torch.zeros_like(neg), "pos_row": torch.arange(8),
             "pos_cell": torch.arange(8) * 3, "pos_g": torch.zeros(8, 4, 3),
             "pos_n": torch.ones(8, dtype=torch.long)}
    _, parts = circnet_loss(logits, torch.zeros(8, 720, 2, 3), batch, neg_ratio=20)
    assert parts["n_neg"] == 160 and parts["n_pos"] == 8
    # the cap cannot exceed the number of negatives
    assert int(hard_negative_mask(logits, neg, 10 ** 6).sum()) == int(neg.sum())


def test_offset_assignment():
    pred = torch.tensor([[[0.1, 0.0, 0.0], [-0.3, 0.0, 0.0]]])
    tgt = torch.zeros(1, 4, 3)
    tgt[0, 0, 0], tgt[0, 1, 0] = -0.3, 0.1
    two = offset_assignment_loss(pred, tgt, torch.tensor([2]))
    assert float(two) < 1e-9  # swapped assignment is found
    one = offset_assignment_loss(pred, tgt, torch.tensor([1]))  # both regress to centre 0
    expect = (0.5 * 0.4 ** 2 + 0.0) / 2
    assert abs(float(one) - expect) < 1e-6
    # three centres: the best pair among them
    tgt[0, 2, 0] = 5.0
    three = offset_assignment_loss(pred, tgt, torch.tensor([3]))
    assert float(three) < 1e-9
