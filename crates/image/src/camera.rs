//! The pinhole camera of `docs/scenes.md`, exactly.
//!
//! Film coordinates `(u, v)` in `[0,1]^2`, `u` to the right and `v` down, map to the camera-frame
//! direction `normalize(((2u-1) tan(vfov/2) aspect, (1-2v) tan(vfov/2), -1))`, with
//! `aspect = width / height` scaling the horizontal tangent. The camera frame has `-z` towards
//! `look_at`, `+y` along the up vector made orthogonal, and `+x = y × z` to the right: for the
//! Cornell camera (eye on +z looking towards -z, up +y) image left is world -x.
//!
//! Pixel `(i, j)` (column `i` from the left, row `j` from the top) covers
//! `u in [i/width, (i+1)/width]`, `v in [j/height, (j+1)/height]`. Its `n x n` stratified samples
//! sit at the centres of the strata, `u = (i + (a + 1/2)/n) / width` (deterministic, so that an
//! image of a mirror-symmetric scene is mirror-symmetric to rounding).

use zonal_core::{DVec3, Ray};
use zonal_scene::Camera;

/// A camera prepared for ray generation: its orthonormal frame and tangents.
#[derive(Clone, Copy, Debug)]
pub struct PinholeCamera {
    eye: DVec3,
    /// World direction of camera +x (image right).
    right: DVec3,
    /// World direction of camera +y (image up).
    up: DVec3,
    /// World direction of camera -z (the viewing direction).
    forward: DVec3,
    /// `tan(vfov/2) * width/height`.
    tan_x: f64,
    /// `tan(vfov/2)`.
    tan_y: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl PinholeCamera {
    /// Prepares `c`. Returns `None` when the frame is degenerate (eye on `look_at`, or up parallel
    /// to the viewing direction) or the image is empty; scene validation rules these out.
    pub fn new(c: &Camera) -> Option<PinholeCamera> {
        let eye = DVec3::from(c.eye);
        // Camera +z points from look_at back to the eye.
        let w = (eye - DVec3::from(c.look_at)).try_normalize()?;
        let right = DVec3::from(c.up).cross(w).try_normalize()?;
        let up = w.cross(right);
        let half = (0.5 * c.vfov_deg).to_radians();
        if c.width == 0 || c.height == 0 || !(half > 0.0 && half < std::f64::consts::FRAC_PI_2) {
            return None;
        }
        let tan_y = half.tan();
        Some(PinholeCamera { eye, right, up, forward: -w, tan_x: tan_y * c.width as f64 / c.height as f64, tan_y, width: c.width, height: c.height })
    }

    /// The unit-direction ray through film point `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Ray {
        let x = (2.0 * u - 1.0) * self.tan_x;
        let y = (1.0 - 2.0 * v) * self.tan_y;
        let d = (x * self.right + y * self.up + self.forward).normalize();
        Ray::new(self.eye, d)
    }

    /// Film coordinates of sample `(a, b)` of `n x n` in pixel `(i, j)`.
    pub fn sample_uv(&self, i: u32, j: u32, a: u32, b: u32, n: u32) -> (f64, f64) {
        let s = 1.0 / n as f64;
        let u = (i as f64 + (a as f64 + 0.5) * s) / self.width as f64;
        let v = (j as f64 + (b as f64 + 0.5) * s) / self.height as f64;
        (u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cornell() -> Camera {
        Camera { name: "main".into(), eye: [0.5, 0.5, 2.2], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 40.0, width: 256, height: 256 }
    }

    #[test]
    fn cornell_mapping_matches_scenes_md() {
        let c = PinholeCamera::new(&cornell()).unwrap();
        let t = 20f64.to_radians().tan();
        for (u, v) in [(0.0, 0.0), (1.0, 0.0), (0.25, 0.75), (0.5, 0.5)] {
            let r = c.ray(u, v);
            // docs/scenes.md: normalize(((2u-1) tan 20deg, (1-2v) tan 20deg, -1)) in world space.
            let want = DVec3::new((2.0 * u - 1.0) * t, (1.0 - 2.0 * v) * t, -1.0).normalize();
            assert!((r.dir - want).length() < 1e-15, "{u} {v}: {:?} vs {want:?}", r.dir);
            assert_eq!(r.origin, DVec3::new(0.5, 0.5, 2.2));
        }
        // Image left is world -x, image top is world +y.
        assert!(c.ray(0.0, 0.5).dir.x < 0.0);
        assert!(c.ray(0.5, 0.0).dir.y > 0.0);
    }

    #[test]
    fn aspect_scales_the_horizontal_tangent() {
        let mut cam = cornell();
        cam.width = 320;
        cam.height = 240;
        let c = PinholeCamera::new(&cam).unwrap();
        let r = c.ray(1.0, 0.5);
        let t = 20f64.to_radians().tan() * 320.0 / 240.0;
        assert!((r.dir.x / -r.dir.z - t).abs() < 1e-14);
        let r = c.ray(0.5, 1.0);
        assert!((r.dir.y / -r.dir.z + 20f64.to_radians().tan()).abs() < 1e-14);
    }

    #[test]
    fn strata_centres_are_mirror_symmetric() {
        let c = PinholeCamera::new(&cornell()).unwrap();
        for (i, a) in [(0, 0), (3, 1), (127, 0)] {
            let (u, _) = c.sample_uv(i, 0, a, 0, 2);
            let (um, _) = c.sample_uv(255 - i, 0, 1 - a, 0, 2);
            assert!((u + um - 1.0).abs() < 1e-15);
        }
        assert_eq!(c.sample_uv(0, 0, 0, 0, 1), (0.5 / 256.0, 0.5 / 256.0));
        assert!(PinholeCamera::new(&Camera { up: [0.0, 0.0, 1.0], ..cornell() }).is_none());
    }
}
