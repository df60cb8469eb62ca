"""Spherical anchor cells around a point (docs/model-contract.md, "Anchor cells").

Patch frame: p at the origin, coordinates already normalised by eta0 / d0.
Cell index t = (i_rho * n_theta + i_theta) * n_phi + i_phi; offsets in cell units (rho, theta, phi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AnchorGrid:
    n_rho: int = 10
    n_theta: int = 12
    n_phi: int = 6
    d_rho: float = 0.02
    d_theta: float = math.pi / 6
    d_phi: float = math.pi / 6

    @property
    def n_cells(self) -> int:
        return self.n_rho * self.n_theta * self.n_phi

    @property
    def radius(self) -> float:
        return self.n_rho * self.d_rho

    def to_metadata(self) -> dict:
        return {
            "n_rho": self.n_rho, "n_theta": self.n_theta, "n_phi": self.n_phi,
            "d_rho": self.d_rho, "d_theta": self.d_theta, "d_phi": self.d_phi,
            "cell_order": "t = (i_rho * n_theta + i_theta) * n_phi + i_phi",
            "offset_order": ["rho", "theta", "phi"],
        }

    @classmethod
    def from_metadata(cls, meta: dict) -> AnchorGrid:
        return cls(int(meta["n_rho"]), int(meta["n_theta"]), int(meta["n_phi"]),
                   float(meta["d_rho"]), float(meta["d_theta"]), float(meta["d_phi"]))

    # ------------------------------------------------------------------ geometry
    @staticmethod
    def to_spherical(c: np.ndarray) -> np.ndarray:
        """Cartesian [..., 3] (f64) -> (rho, theta, phi) [..., 3]."""
        c = np.asarray(c, dtype=np.float64)
        rho = np.linalg.norm(c, axis=-1)
        theta = np.arctan2(c[..., 1], c[..., 0])
        with np.errstate(invalid="ignore", divide="ignore"):
            sz = np.where(rho > 0, c[..., 2] / np.where(rho > 0, rho, 1.0), 0.0)
        phi = np.arcsin(np.clip(sz, -1.0, 1.0))
        return np.stack([rho, theta, phi], axis=-1)

    @staticmethod
    def to_cartesian(sph: np.ndarray) -> np.ndarray:
        rho, theta, phi = sph[..., 0], sph[..., 1], sph[..., 2]
        cp = np.cos(phi)
        return np.stack([rho * cp * np.cos(theta), rho * cp * np.sin(theta), rho * np.sin(phi)], axis=-1)

    def cell_indices(self, sph: np.ndarray):
        """(i_rho, i_theta, i_phi, in_range) for spherical coordinates [..., 3]."""
        i_rho = np.floor(sph[..., 0] / self.d_rho).astype(np.int64)
        in_range = i_rho < self.n_rho
        i_rho = np.clip(i_rho, 0, self.n_rho - 1)
        i_theta = np.clip(np.floor((sph[..., 1] + math.pi) / self.d_theta).astype(np.int64), 0, self.n_theta - 1)
        i_phi = np.clip(np.floor((sph[..., 2] + math.pi / 2) / self.d_phi).astype(np.int64), 0, self.n_phi - 1)
        return i_rho, i_theta, i_phi, in_range

    def flat_index(self, i_rho, i_theta, i_phi):
        return (i_rho * self.n_theta + i_theta) * self.n_phi + i_phi

    def unflat(self, t):
        t = np.asarray(t, dtype=np.int64)
        i_phi = t % self.n_phi
        i_theta = (t // self.n_phi) % self.n_theta
        i_rho = t // (self.n_phi * self.n_theta)
        return i_rho, i_theta, i_phi

    def anchor_centres(self, t) -> np.ndarray:
        """Anchor centre (rho, theta, phi) of cell indices t [...] -> [..., 3]."""
        i_rho, i_theta, i_phi = self.unflat(t)
        return np.stack([(i_rho + 0.5) * self.d_rho,
                         -math.pi + (i_theta + 0.5) * self.d_theta,
                         -math.pi / 2 + (i_phi + 0.5) * self.d_phi], axis=-1)

    def steps(self) -> np.ndarray:
        return np.array([self.d_rho, self.d_theta, self.d_phi], dtype=np.float64)

    def match(self, c: np.ndarray):
        """Match cartesian centres [..., 3] to cells.

        Returns (t, offsets, in_range): t int64 [...], offsets f64 [..., 3] in cell units,
        in_range bool [...] (False: rho >= R, the centre is unreachable).
        """
        sph = self.to_spherical(c)
        i_rho, i_theta, i_phi, in_range = self.cell_indices(sph)
        t = self.flat_index(i_rho, i_theta, i_phi)
        g = (sph - self.anchor_centres(t)) / self.steps()
        return t, g, in_range

    def decode(self, t, g) -> np.ndarray:
        """Offsets g [..., 3] of cells t [...] back to cartesian centres [..., 3] (f64)."""
        sph = self.anchor_centres(t) + np.asarray(g, dtype=np.float64) * self.steps()
        sph[..., 0] = np.maximum(sph[..., 0], 0.0)
        return self.to_cartesian(sph)


DEFAULT_GRID = AnchorGrid()
