//! Placements that keep boxes axis-aligned: the local axes are the world axes, permuted and/or
//! negated, all scaled by one factor. Zones are axis-aligned boxes, so only these placements map a
//! voxel exactly onto a box of the zone grid; any other is refused.

use zonal_core::DVec3;
use zonal_scene::Placement;

/// A placement that maps local axis `a` to world axis `perm[a]` with sign `sign[a]`, times `scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisPlacement {
    /// World position of local (0, 0, 0).
    pub origin: DVec3,
    /// World axis of each local axis.
    pub perm: [usize; 3],
    /// Sign of each local axis in the world (+1 or -1).
    pub sign: [f64; 3],
    /// Length of each placed axis (world metres per local unit).
    pub scale: f64,
}

impl AxisPlacement {
    /// Checks `p`; the error says which axis is not allowed and why.
    pub fn new(p: &Placement) -> Result<Self, String> {
        let axes = [("x_axis", p.x_axis), ("y_axis", p.y_axis), ("z_axis", p.z_axis)];
        let mut perm = [0usize; 3];
        let mut sign = [0.0; 3];
        let scale = p.x_axis.iter().map(|c| c.abs()).fold(0.0, f64::max);
        for (a, (name, v)) in axes.iter().enumerate() {
            let nonzero: Vec<usize> = (0..3).filter(|&c| v[c] != 0.0).collect();
            if nonzero.len() != 1 {
                return Err(format!(
                    "{name} {v:?} is not along a world axis: a VDB medium's axes must be the world axes, permuted and/or negated and all of one length (zones are axis-aligned boxes)"
                ));
            }
            let c = nonzero[0];
            if ((v[c].abs() - scale) / scale).abs() > 1e-12 {
                return Err(format!("{name} {v:?} has length {} but x_axis has length {scale}: the placement must scale all axes alike", v[c].abs()));
            }
            perm[a] = c;
            sign[a] = v[c].signum();
        }
        if perm[0] == perm[1] || perm[1] == perm[2] || perm[0] == perm[2] {
            return Err("two axes map to the same world axis".into());
        }
        Ok(AxisPlacement { origin: DVec3::from(p.origin), perm, sign, scale })
    }

    /// The world box of the local box `[lo, hi]`.
    pub fn map_box(&self, lo: DVec3, hi: DVec3) -> (DVec3, DVec3) {
        let mut wlo = self.origin;
        let mut whi = self.origin;
        for a in 0..3 {
            let w = self.perm[a];
            let (x0, x1) = (self.sign[a] * self.scale * lo[a], self.sign[a] * self.scale * hi[a]);
            wlo[w] += x0.min(x1);
            whi[w] += x0.max(x1);
        }
        (wlo, whi)
    }

    /// World volume per local unit volume.
    pub fn volume_scale(&self) -> f64 {
        self.scale.powi(3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blender_fire_turn_maps_the_domain_as_scenes_md_says() {
        let p = Placement { origin: [-1.0, 0.0, 1.0], x_axis: [1.0, 0.0, 0.0], y_axis: [0.0, 0.0, -1.0], z_axis: [0.0, 1.0, 0.0] };
        let a = AxisPlacement::new(&p).unwrap();
        let (lo, hi) = a.map_box(DVec3::ZERO, DVec3::splat(2.0));
        assert_eq!((lo, hi), (DVec3::new(-1.0, 0.0, -1.0), DVec3::new(1.0, 2.0, 1.0)));
        // Agrees with the scene crate's general affine map at the corners.
        for c in [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]] {
            let w = DVec3::from(p.apply(c));
            assert!(w.cmpge(lo).all() && w.cmple(hi).all());
        }
        let (l2, h2) = a.map_box(DVec3::new(0.5, 0.25, 0.0), DVec3::new(1.0, 0.5, 0.1));
        assert_eq!((l2, h2), (DVec3::new(-0.5, 0.0, 0.5), DVec3::new(0.0, 0.1, 0.75)));
    }

    #[test]
    fn refuses_rotations_and_uneven_scales() {
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let rot = Placement { x_axis: [r, r, 0.0], y_axis: [-r, r, 0.0], ..Default::default() };
        assert!(AxisPlacement::new(&rot).unwrap_err().contains("x_axis"));
        let uneven = Placement { y_axis: [0.0, 2.0, 0.0], ..Default::default() };
        assert!(AxisPlacement::new(&uneven).unwrap_err().contains("must scale all axes alike"));
        let s = AxisPlacement::new(&Placement { x_axis: [0.0, 0.0, -3.0], y_axis: [3.0, 0.0, 0.0], z_axis: [0.0, 3.0, 0.0], ..Default::default() }).unwrap();
        assert_eq!(s.volume_scale(), 27.0);
    }
}
