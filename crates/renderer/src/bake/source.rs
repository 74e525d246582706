//! The source tables of the baked render: `H^rest + H_d` at the corners of every bake cell, at
//! the nodes of refined cells, and the smooth 2 x 2 x 2 blocks crossed as one piece.

use super::{Bake, NOT_REFINED};
use crate::field::trilinear_in;
use rayon::prelude::*;
use zonal_core::{DVec3, ZoneGrid, VACUUM};

/// A bake cell with no zone in [`SourceCells::slot`].
pub const NO_SOURCE: u32 = u32::MAX;
/// Marks a refined bake cell in [`SourceCells::slot`]; the low bits are its index among the
/// refined cells (the bake's order), whose source is tabulated on its own node lattice.
pub const REFINED_FLAG: u32 = 1 << 31;

/// The scattering source `H^rest + H_d` at the eight corners of every bake cell that holds a zone
/// and is not refined, so that the baked render's march evaluates one trilinear interpolation per
/// point. `H^rest` is trilinear in its zone cell (plus the zone's offset), so its values at the
/// corners of a bake cell inside that zone reproduce it there exactly.
pub struct SourceCells {
    /// Per bake cell: its slot in `corners`, [`NO_SOURCE`], or [`REFINED_FLAG`] with its index
    /// among the refined cells.
    pub slot: Vec<u32>,
    /// Per slot and band: 8 corners (x fastest).
    pub corners: Vec<f32>,
    /// Per slot: its zone's grid cell (the source is continuous between two cells of one zone).
    pub zone: Vec<u32>,
    /// Per refined cell: its level and H^rest + H_d at its nodes, laid out as the bake's
    /// refined nodes (`Bake::refined_start`).
    pub refined_level: Vec<u32>,
    /// See `refined_level`.
    pub refined_start: Vec<u64>,
    /// See `refined_level` (band fastest).
    pub refined: Vec<f32>,
    /// Blocks of 2 x 2 x 2 ordinary cells whose own 8 corners give the source at every node of
    /// their cells to [`COARSE_TOLERANCE`]: a camera ray crosses such a block as one piece.
    pub coarse: Option<CoarseCells>,
}

/// [`SourceCells::coarse`]: the grid of 2 x 2 x 2 bake-cell blocks, per block its slot in
/// `corners` or [`NO_SOURCE`] (cross its cells one by one), per slot and band 8 corners.
#[derive(Clone, Debug)]
pub struct CoarseCells {
    /// The block grid (the bake grid's origin, `factor` times its cell).
    pub grid: ZoneGrid,
    /// Bake cells per block edge.
    pub factor: u32,
    /// Per block: its slot in `corners`, or [`NO_SOURCE`].
    pub slot: Vec<u32>,
    /// Per slot and band: 8 corners (x fastest).
    pub corners: Vec<f32>,
}

/// A block is crossed as one piece where its corners' trilinear interpolation misses no node of
/// its cells by more than this fraction of the block's largest source (per band).
pub const COARSE_TOLERANCE: f64 = 0.005;

/// Trilinear interpolation of 8 corners per band (`c[b * 8 + d]`, x fastest) at fraction `f`.
#[inline]
fn trilinear8(c: &[f32], f: DVec3, out: &mut [f64]) {
    // In f32 like the corners (8 lanes): the image is f32 too.
    let (fx, fy, fz) = (f.x as f32, f.y as f32, f.z as f32);
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    let w: [f32; 8] = [gx * gy * gz, fx * gy * gz, gx * fy * gz, fx * fy * gz, gx * gy * fz, fx * gy * fz, gx * fy * fz, fx * fy * fz];
    for (o, c) in out.iter_mut().zip(c.chunks_exact(8)) {
        let mut v = [0f32; 8];
        for d in 0..8 {
            v[d] = w[d] * c[d];
        }
        *o = ((v[0] + v[4]) + (v[1] + v[5]) + ((v[2] + v[6]) + (v[3] + v[7]))) as f64;
    }
}

impl CoarseCells {
    /// The blocks of `fine` (slots and corners of the bake grid `g`) that pass the tolerance.
    fn new(g: &ZoneGrid, slot: &[u32], corners: &[f32], nb: usize, factor: u32) -> CoarseCells {
        let grid = ZoneGrid { origin: g.origin, cell: g.cell.map(|c| factor as f64 * c), dims: g.dims.map(|d| d.div_ceil(factor)) };
        let blocks = grid.cell_count();
        let fu = factor as usize;
        let smooth: Vec<Option<Vec<f32>>> = (0..blocks as u32)
            .into_par_iter()
            .map(|b| {
                let [bi, bj, bk] = grid.coords(b);
                let mut fine = vec![0u32; fu * fu * fu];
                for (q, f) in fine.iter_mut().enumerate() {
                    let (i, j, k) = (factor * bi + (q % fu) as u32, factor * bj + ((q / fu) % fu) as u32, factor * bk + (q / (fu * fu)) as u32);
                    if i >= g.dims[0] || j >= g.dims[1] || k >= g.dims[2] {
                        return None;
                    }
                    *f = slot[g.linear(i, j, k) as usize];
                    if *f == NO_SOURCE || *f & REFINED_FLAG != 0 {
                        return None;
                    }
                }
                // Corner d of the block is corner d of the fine cell in that corner.
                let mut own = vec![0f32; 8 * nb];
                for d in 0..8 {
                    let q = (d & 1) * (fu - 1) + fu * (((d >> 1) & 1) * (fu - 1)) + fu * fu * (((d >> 2) & 1) * (fu - 1));
                    for b in 0..nb {
                        own[b * 8 + d] = corners[fine[q] as usize * 8 * nb + b * 8 + d];
                    }
                }
                let (mut want, mut got) = (vec![0.0; nb], vec![0.0; nb]);
                let mut scale = vec![0f64; nb];
                let mut miss = vec![0f64; nb];
                for (q, &f) in fine.iter().enumerate() {
                    let base = DVec3::new((q % fu) as f64, ((q / fu) % fu) as f64, (q / (fu * fu)) as f64);
                    for e in 0..8 {
                        let at = (base + DVec3::new((e & 1) as f64, ((e >> 1) & 1) as f64, ((e >> 2) & 1) as f64)) / factor as f64;
                        for b in 0..nb {
                            want[b] = corners[f as usize * 8 * nb + b * 8 + e] as f64;
                        }
                        trilinear8(&own, at, &mut got);
                        for b in 0..nb {
                            scale[b] = scale[b].max(want[b].abs());
                            miss[b] = miss[b].max((want[b] - got[b]).abs());
                        }
                    }
                }
                miss.iter().zip(&scale).all(|(m, s)| *m <= COARSE_TOLERANCE * s).then_some(own)
            })
            .collect();
        let mut slot = vec![NO_SOURCE; blocks];
        let mut corners = vec![];
        for (b, own) in smooth.into_iter().enumerate() {
            if let Some(own) = own {
                slot[b] = (corners.len() / (8 * nb)) as u32;
                corners.extend(own);
            }
        }
        CoarseCells { grid, factor, slot, corners }
    }

    /// The source at fraction `f` of the block in slot `slot` into `out`.
    #[inline]
    pub fn at(&self, slot: u32, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        trilinear8(&self.corners[slot as usize * 8 * nb..(slot as usize + 1) * 8 * nb], f, out);
    }
}

impl SourceCells {
    /// The table for `bake` and the remainder field `rest` (its zone grid the bake's base).
    pub fn new(bake: &Bake, rest: &crate::field::Field) -> SourceCells {
        let (Some(g), Some(zg)) = (bake.grid.as_ref(), rest.grid.as_ref()) else {
            return SourceCells { slot: vec![], corners: vec![], zone: vec![], refined_level: vec![], refined_start: vec![], refined: vec![], coarse: None };
        };
        let nb = bake.bands;
        let cells = g.cell_count();
        let mut slot = vec![NO_SOURCE; cells];
        let mut live = vec![];
        for c in 0..cells as u32 {
            let zc = bake.zone_cell(zg, c);
            if rest.cell_zone[zc as usize] == VACUUM {
                continue;
            }
            if bake.is_refined(c) {
                slot[c as usize] = REFINED_FLAG | bake.cell_refined[c as usize];
            } else {
                slot[c as usize] = live.len() as u32;
                live.push(c);
            }
        }
        let mut corners = vec![0f32; live.len() * 8 * nb];
        corners.par_chunks_mut(8 * nb).zip(live.par_iter()).for_each(|(out, &c)| {
            let zc = bake.zone_cell(zg, c);
            let lo = g.cell_min(c);
            let (mut a, mut b) = (vec![0.0; nb], vec![0.0; nb]);
            for d in 0..8usize {
                let p = lo + DVec3::from(g.cell) * DVec3::new((d & 1) as f64, ((d >> 1) & 1) as f64, ((d >> 2) & 1) as f64);
                rest.zone_b_at(zg, zc, p, &mut a);
                // The corner of this cell, exactly: the bake's own node value.
                let f = DVec3::new((d & 1) as f64, ((d >> 1) & 1) as f64, ((d >> 2) & 1) as f64);
                let [i, j, k] = g.coords(c);
                let (cx, cy) = (g.dims[0] as usize + 1, g.dims[1] as usize + 1);
                trilinear_in(&bake.medium, cx, cy, i as usize + cx * (j as usize + cy * k as usize), f, &mut b);
                for q in 0..nb {
                    out[q * 8 + d] = (a[q] + b[q]) as f32;
                }
            }
        });
        let zone = live.iter().map(|&c| bake.zone_cell(zg, c)).collect();
        // (Blocks of 4 x 4 x 4 pass nowhere on cornell-fog at this tolerance: not kept.)
        let coarse = Some(CoarseCells::new(g, &slot, &corners, nb, 2));
        // The refined cells' nodes: the remainder's zone field there plus the bake's H_d.
        let mut refined = vec![0f32; bake.refined.len()];
        let mut owner = vec![0u32; bake.refined_level.len()];
        for (c, &r) in bake.cell_refined.iter().enumerate() {
            if r != NOT_REFINED {
                owner[r as usize] = c as u32;
            }
        }
        let chunks: Vec<&mut [f32]> = {
            let mut rest_of = refined.as_mut_slice();
            let mut v = vec![];
            for r in 0..bake.refined_level.len() {
                let n = (bake.refined_start[r + 1] - bake.refined_start[r]) as usize * nb;
                let (a, b) = rest_of.split_at_mut(n);
                v.push(a);
                rest_of = b;
            }
            v
        };
        chunks.into_par_iter().enumerate().for_each(|(r, out)| {
            let c = owner[r];
            let (level, lo) = (bake.refined_level[r], g.cell_min(c));
            let m = level as usize + 1;
            let zc = bake.zone_cell(zg, c);
            let nodes = &bake.refined[bake.refined_start[r] as usize * nb..bake.refined_start[r + 1] as usize * nb];
            let mut a = vec![0.0; nb];
            for q in 0..m * m * m {
                let (i, j, k) = (q % m, (q / m) % m, q / (m * m));
                let p = lo + DVec3::from(g.cell) * DVec3::new(i as f64, j as f64, k as f64) / level as f64;
                rest.zone_b_at(zg, zc, p, &mut a);
                for b in 0..nb {
                    out[q * nb + b] = (a[b] + nodes[q * nb + b] as f64) as f32;
                }
            }
        });
        SourceCells { slot, corners, zone, refined_level: bake.refined_level.clone(), refined_start: bake.refined_start.clone(), refined, coarse }
    }

    /// The source at fraction `f` of refined cell `r` (the low bits of its slot) into `out`.
    #[inline]
    pub fn refined_at(&self, r: usize, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        let level = self.refined_level[r];
        let m = level as usize + 1;
        let q = f * level as f64;
        let a = [(q.x as usize).min(m - 2), (q.y as usize).min(m - 2), (q.z as usize).min(m - 2)];
        let fr = DVec3::new(q.x - a[0] as f64, q.y - a[1] as f64, q.z - a[2] as f64);
        let block = &self.refined[self.refined_start[r] as usize * nb..self.refined_start[r + 1] as usize * nb];
        trilinear_in(block, m, m, a[0] + m * (a[1] + m * a[2]), fr, out);
    }

    /// The source at fraction `f` of the cell in slot `slot` into `out`.
    #[inline]
    pub fn at(&self, slot: u32, f: DVec3, out: &mut [f64]) {
        let nb = out.len();
        trilinear8(&self.corners[slot as usize * 8 * nb..(slot as usize + 1) * 8 * nb], f, out);
    }
}
