//! The anchor grid: spherical cells around the patch centre (docs/model-contract.md,
//! "Anchor cells"). This is the single source of truth on the Rust side; everything that maps a
//! circumcentre to a cell or a cell + offset to a circumcentre goes through here.

use std::f64::consts::{FRAC_PI_2, PI};

use super::config::AnchorConfig;

/// Spherical anchor grid; all maths in f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnchorGrid {
    pub n_rho: usize,
    pub n_theta: usize,
    pub n_phi: usize,
    pub d_rho: f64,
    pub d_theta: f64,
    pub d_phi: f64,
}

/// Spherical coordinates `(rho, theta, phi)` of a point in the patch frame.
pub fn spherical(c: [f64; 3]) -> [f64; 3] {
    let rho = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let theta = c[1].atan2(c[0]);
    let phi = if rho > 0.0 {
        (c[2] / rho).clamp(-1.0, 1.0).asin()
    } else {
        0.0
    };
    [rho, theta, phi]
}

/// Cartesian point from `(rho, theta, phi)`.
pub fn cartesian(s: [f64; 3]) -> [f64; 3] {
    let [rho, theta, phi] = s;
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    [rho * cp * ct, rho * cp * st, rho * sp]
}

impl AnchorGrid {
    pub fn from_config(a: &AnchorConfig) -> Self {
        AnchorGrid {
            n_rho: a.n_rho,
            n_theta: a.n_theta,
            n_phi: a.n_phi,
            d_rho: a.d_rho,
            d_theta: a.d_theta,
            d_phi: a.d_phi,
        }
    }

    /// Number of cells `T`.
    pub fn n_cells(&self) -> usize {
        self.n_rho * self.n_theta * self.n_phi
    }

    /// Cell index from its integer coordinates.
    pub fn cell_index(&self, i_rho: usize, i_theta: usize, i_phi: usize) -> usize {
        (i_rho * self.n_theta + i_theta) * self.n_phi + i_phi
    }

    /// Integer coordinates `(i_rho, i_theta, i_phi)` of cell `t`.
    pub fn cell_coords(&self, t: usize) -> (usize, usize, usize) {
        let i_phi = t % self.n_phi;
        let rest = t / self.n_phi;
        (rest / self.n_theta, rest % self.n_theta, i_phi)
    }

    /// Anchor centre `(a_rho, a_theta, a_phi)` of cell `t`.
    pub fn centre(&self, t: usize) -> [f64; 3] {
        let (ir, it, ip) = self.cell_coords(t);
        [
            (ir as f64 + 0.5) * self.d_rho,
            -PI + (it as f64 + 0.5) * self.d_theta,
            -FRAC_PI_2 + (ip as f64 + 0.5) * self.d_phi,
        ]
    }

    /// The cell holding point `c` (patch frame), with the offsets `g` in cell units; `None` when
    /// the point is out of range (`i_rho >= n_rho`) or not finite.
    pub fn locate(&self, c: [f64; 3]) -> Option<(usize, [f64; 3])> {
        let s = spherical(c);
        if !s.iter().all(|v| v.is_finite()) {
            return None;
        }
        let [rho, theta, phi] = s;
        let fr = (rho / self.d_rho).floor();
        if fr >= self.n_rho as f64 {
            return None;
        }
        let ir = fr.max(0.0) as usize;
        let it = (((theta + PI) / self.d_theta).floor().max(0.0) as usize).min(self.n_theta - 1);
        let ip = (((phi + FRAC_PI_2) / self.d_phi).floor().max(0.0) as usize).min(self.n_phi - 1);
        let t = self.cell_index(ir, it, ip);
        let a = self.centre(t);
        let g = [
            (rho - a[0]) / self.d_rho,
            (theta - a[1]) / self.d_theta,
            (phi - a[2]) / self.d_phi,
        ];
        Some((t, g))
    }

    /// Spherical coordinates decoded from cell `t` and offsets `g` (cell units); rho is clamped
    /// at 0 from below.
    pub fn decode_spherical(&self, t: usize, g: [f64; 3]) -> [f64; 3] {
        let a = self.centre(t);
        [
            (a[0] + g[0] * self.d_rho).max(0.0),
            a[1] + g[1] * self.d_theta,
            a[2] + g[2] * self.d_phi,
        ]
    }

    /// Cartesian circumcentre (patch frame) decoded from cell `t` and offsets `g`.
    pub fn decode(&self, t: usize, g: [f32; 3]) -> [f64; 3] {
        cartesian(self.decode_spherical(t, [g[0] as f64, g[1] as f64, g[2] as f64]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> AnchorGrid {
        AnchorGrid {
            n_rho: 10,
            n_theta: 12,
            n_phi: 6,
            d_rho: 0.02,
            d_theta: PI / 6.0,
            d_phi: PI / 6.0,
        }
    }

    #[test]
    fn coords_roundtrip() {
        let g = grid();
        assert_eq!(g.n_cells(), 720);
        for t in 0..720 {
            let (a, b, c) = g.cell_coords(t);
            assert_eq!(g.cell_index(a, b, c), t);
        }
    }

    #[test]
    fn locate_decode_roundtrip() {
        let g = grid();
        for t in 0..720 {
            let c = g.decode(t, [0.3, -0.2, 0.1]);
            let (t2, off) = g.locate(c).unwrap();
            assert_eq!(t2, t);
            // Offsets enter as f32: 0.3f32 differs from 0.3 by ~1e-8.
            assert!((off[0] - 0.3).abs() < 1e-6 && (off[1] + 0.2).abs() < 1e-6);
            assert!((off[2] - 0.1).abs() < 1e-6);
        }
        assert!(g.locate([0.25, 0.0, 0.0]).is_none());
        assert_eq!(g.locate([1e-3, 0.0, 0.0]).unwrap().0, g.cell_index(0, 6, 3));
    }
}
