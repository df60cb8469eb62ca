"""CircNet star-conv detector (architecture id circnet-star-v1, docs/model-contract.md)."""
from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field

import torch
from torch import nn

ARCHITECTURE = "circnet-star-v1"


@dataclass
class ModelConfig:
    point: list[int] = field(default_factory=lambda: [32, 32, 32])
    star_beta: int = 16
    global_: list[int] = field(default_factory=lambda: [512, 512])
    k: int = 50
    pe_levels: int = 16
    n_cells: int = 720
    s: int = 2

    def widths(self) -> dict:
        return {"point": list(self.point), "star_beta": int(self.star_beta), "global": list(self.global_)}

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        d = dict(d)
        if "global" in d:
            d["global_"] = d.pop("global")
        return cls(**d)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["global"] = d.pop("global_")
        return d


def pe_matrix(levels: int = 16) -> torch.Tensor:
    """F [3, 3L]: F[c, c*L + i] = 2^i."""
    f = torch.zeros(3, 3 * levels, dtype=torch.float32)
    for c in range(3):
        for i in range(levels):
            f[c, c * levels + i] = float(2 ** i)
    return f


class CircNet(nn.Module):
    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        self.cfg = cfg or ModelConfig()
        c = self.cfg
        if len(c.point) < 1 or len(c.global_) < 1:
            raise ValueError("point and global widths must be non-empty")
        self.register_buffer("freq", pe_matrix(c.pe_levels))
        dims = [3 + 6 * c.pe_levels] + list(c.point)
        self.point = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(dims))
        ch = c.point[-1]
        self.star = nn.Linear(ch, ch * c.star_beta)
        gdims = [ch * c.star_beta] + list(c.global_)
        self.glob = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(gdims))
        self.head_logit = nn.Linear(gdims[-1], c.n_cells)
        self.head_offset = nn.Linear(gdims[-1], c.n_cells * c.s * 3)

    def features(self, patch: torch.Tensor) -> torch.Tensor:
        b, k, _ = patch.shape
        xf = patch @ self.freq
        h = torch.cat([patch, torch.sin(xf), torch.cos(xf)], dim=-1)
        for lin in self.point:
            h = torch.relu(lin(h))
        ch = self.cfg.point[-1]
        g = torch.relu(self.star(h)).view(b, k, ch, self.cfg.star_beta)
        s = torch.einsum("bkcj,bkc->bcj", g, h).reshape(b, -1)  # = sum_k g * h[..., None]
        z = s
        for lin in self.glob:
            z = torch.relu(lin(z))
        return z

    def forward(self, patch: torch.Tensor):
        z = self.features(patch)
        logits = self.head_logit(z)
        offsets = self.head_offset(z).view(patch.shape[0], self.cfg.n_cells, self.cfg.s, 3)
        return logits, offsets

    def forward_train(self, patch: torch.Tensor, pos_row: torch.Tensor, pos_cell: torch.Tensor):
        """Logits [B, T] and the offsets of the given (row, cell) pairs only [P, S, 3].

        Same maths as forward(); skips the offset head for the cells without a target.
        """
        z = self.features(patch)
        logits = self.head_logit(z)
        n = self.cfg.s * 3
        w = self.head_offset.weight.view(self.cfg.n_cells, n, -1)[pos_cell]  # [P, S*3, G]
        b = self.head_offset.bias.view(self.cfg.n_cells, n)[pos_cell]
        off = torch.einsum("pg,pkg->pk", z[pos_row], w) + b
        return logits, off.view(-1, self.cfg.s, 3)

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


def macs_per_patch(cfg: ModelConfig) -> int:
    """Multiply-adds of one patch as the Rust and WGSL detectors run it: every layer up to the
    logits; the offset head only for the cells above the threshold (a handful), left out."""
    dims = [3 + 6 * cfg.pe_levels] + list(cfg.point)
    ch = cfg.point[-1]
    star = ch * cfg.star_beta
    gdims = [star] + list(cfg.global_)
    return (cfg.k * sum(a * b for a, b in itertools.pairwise(dims)) + cfg.k * ch * star + cfg.k * star
            + sum(a * b for a, b in itertools.pairwise(gdims)) + gdims[-1] * cfg.n_cells)


def widen(small: CircNet, cfg: ModelConfig, seed: int = 0) -> CircNet:
    """A CircNet of the wider `cfg` that computes exactly what `small` computes.

    Net2Net-style: the old units keep their weights (and get zero weights from the new inputs),
    the new units get fresh incoming weights and zero outgoing weights. Training then starts from
    the small model's function and the new units learn from the first step (their outgoing
    weights have a gradient), instead of a cold start that would lose the warm start's recall.
    """
    s = small.cfg
    same = ("k", "pe_levels", "n_cells", "s")
    if any(getattr(s, f) != getattr(cfg, f) for f in same):
        raise ValueError(f"widen keeps {', '.join(same)}; only the widths may change")
    if len(s.point) != len(cfg.point) or len(s.global_) != len(cfg.global_):
        raise ValueError(f"widen keeps the number of layers: {s.widths()} -> {cfg.widths()}")
    if any(a > b for a, b in zip(s.point + s.global_ + [s.star_beta], cfg.point + cfg.global_ + [cfg.star_beta])):
        raise ValueError(f"widen only widens: {s.widths()} -> {cfg.widths()}")
    torch.manual_seed(seed)
    big = CircNet(cfg)

    def ar(n):
        return torch.arange(n)

    # where each old feature sits in the wider model: appended units, and the star's (c, j)
    # layout (index c * beta + j) re-strided to the new beta
    star_map = (ar(s.point[-1])[:, None] * cfg.star_beta + ar(s.star_beta)[None, :]).reshape(-1)

    def copy(dst: nn.Linear, src: nn.Linear, rows: torch.Tensor, cols: torch.Tensor):
        dst.weight[rows] = 0.0  # old units ignore the new inputs
        dst.weight[rows[:, None], cols[None, :]] = src.weight
        dst.bias[rows] = src.bias

    with torch.no_grad():
        cols = ar(3 + 6 * s.pe_levels)
        for dst, src, w in zip(big.point, small.point, s.point):
            copy(dst, src, ar(w), cols)
            cols = ar(w)
        copy(big.star, small.star, star_map, cols)
        cols = star_map
        for dst, src, w in zip(big.glob, small.glob, s.global_):
            copy(dst, src, ar(w), cols)
            cols = ar(w)
        copy(big.head_logit, small.head_logit, ar(s.n_cells), cols)
        copy(big.head_offset, small.head_offset, ar(s.n_cells * s.s * 3), cols)
    return big
