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
