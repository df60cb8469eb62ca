"""CircNet loss: BCE with hard negative mining + smooth-L1 offsets with best assignment."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def hard_negative_mask(logits: torch.Tensor, negatives: torch.Tensor, n_keep: int) -> torch.Tensor:
    """Boolean mask of the n_keep negatives with the highest logits over the whole batch."""
    flat = logits.detach().reshape(-1).masked_fill(~negatives.reshape(-1), float("-inf"))
    n_keep = int(min(n_keep, int(negatives.sum())))
    mask = torch.zeros_like(flat, dtype=torch.bool)
    if n_keep > 0:
        mask[torch.topk(flat, n_keep).indices] = True
    return mask.view_as(logits)


def offset_assignment_loss(pred: torch.Tensor, target: torch.Tensor, count: torch.Tensor,
                           delta: float = 1.0) -> torch.Tensor:
    """pred [P, 2, 3], target [P, M, 3], count [P] -> per-cell loss [P].

    count == 1: both predictions regress to the centre; count >= 2: the best (minimum loss)
    assignment of the two predictions to two distinct centres among the first M.
    """
    cost = F.smooth_l1_loss(pred[:, :, None, :].expand(-1, -1, target.shape[1], -1),
                            target[:, None, :, :].expand(-1, pred.shape[1], -1, -1),
                            reduction="none", beta=delta).sum(-1)  # [P, 2, M]
    m = target.shape[1]
    total = cost[:, 0, :, None] + cost[:, 1, None, :]  # [P, M, M]
    ar = torch.arange(m, device=pred.device)
    valid = (ar[None, :] < count[:, None])
    pair_ok = valid[:, :, None] & valid[:, None, :] & (ar[:, None] != ar[None, :])[None]
    single = (count == 1)[:, None, None] & (ar[:, None] == 0)[None] & (ar[None, :] == 0)[None]
    ok = pair_ok | single
    total = total.masked_fill(~ok, float("inf"))
    return total.reshape(total.shape[0], -1).min(dim=1).values / 2.0


def circnet_loss(logits, offsets, batch: dict, neg_ratio: float = 20.0, w_cls: float = 1.0,
                 w_off: float = 1.0, delta: float = 1.0, offsets_are_positive: bool = False):
    """logits [B, T]; offsets [B, T, S, 3], or [P, S, 3] for the batch's positive cells (in
    batch["pos_row"], batch["pos_cell"] order) when offsets_are_positive."""
    occ, ignore = batch["occ"], batch["ignore"]
    pos = occ > 0.5
    n_pos = int(pos.sum())
    bce = F.binary_cross_entropy_with_logits(logits, occ, reduction="none")
    pos_loss = bce[pos].mean() if n_pos > 0 else logits.sum() * 0
    negatives = ~pos & ~ignore
    neg_mask = hard_negative_mask(logits, negatives, int(neg_ratio * max(n_pos, 1)))
    neg_loss = bce[neg_mask].mean() if bool(neg_mask.any()) else logits.sum() * 0
    if batch["pos_row"].numel() > 0:
        pred = offsets if offsets_are_positive else offsets[batch["pos_row"], batch["pos_cell"]]
        off_loss = offset_assignment_loss(pred, batch["pos_g"], batch["pos_n"], delta).mean()
    else:
        off_loss = offsets.sum() * 0
    total = w_cls * (pos_loss + neg_loss) + w_off * off_loss
    return total, {"loss": float(total.detach()), "bce_pos": float(pos_loss.detach()), "bce_neg": float(neg_loss.detach()),
                   "offset": float(off_loss.detach()), "n_pos": n_pos, "n_neg": int(neg_mask.sum())}
