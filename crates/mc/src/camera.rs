//! The pinhole camera of SCENES.md, exactly: film (u, v) in [0,1]^2 (u right, v down) maps to the
//! camera-frame direction `normalize(((2u-1) tan(vfov/2) aspect, (1-2v) tan(vfov/2), -1))`, with
//! `aspect = width / height`; the camera frame's -z looks at `look_at`, +y is `up` made
//! orthogonal, +x is `forward x up` (so image left is world -x for the reference cameras).

use zonal_core::{DVec3, Ray};

/// A pinhole camera with its image size.
#[derive(Clone, Copy, Debug)]
pub struct PinholeCamera {
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    forward: DVec3,
    tan_half: f64,
    aspect: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl PinholeCamera {
    /// The camera of a scene camera (validated: eye != look_at, up not parallel to the view).
    pub fn new(c: &zonal_scene::Camera) -> PinholeCamera {
        let eye = DVec3::from(c.eye);
        let forward = (DVec3::from(c.look_at) - eye).normalize();
        let right = forward.cross(DVec3::from(c.up)).normalize();
        let up = right.cross(forward);
        PinholeCamera {
            eye,
            right,
            up,
            forward,
            tan_half: (0.5 * c.vfov_deg).to_radians().tan(),
            aspect: c.width as f64 / c.height as f64,
            width: c.width,
            height: c.height,
        }
    }

    /// The ray through film point (u, v).
    pub fn ray(&self, u: f64, v: f64) -> Ray {
        let x = (2.0 * u - 1.0) * self.tan_half * self.aspect;
        let y = (1.0 - 2.0 * v) * self.tan_half;
        Ray::new(self.eye, (self.right * x + self.up * y + self.forward).normalize())
    }

    /// The ray through the point (`dx`, `dy`) in [0,1)^2 of pixel (i, j) (column i from the left,
    /// row j from the top).
    pub fn pixel_ray(&self, i: u32, j: u32, dx: f64, dy: f64) -> Ray {
        self.ray((i as f64 + dx) / self.width as f64, (j as f64 + dy) / self.height as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(w: u32, h: u32) -> PinholeCamera {
        PinholeCamera::new(&zonal_scene::Camera { name: "main".into(), eye: [0.5, 0.5, 2.2], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 40.0, width: w, height: h })
    }

    #[test]
    fn reference_camera_mapping() {
        let c = cam(256, 256);
        let t = 20f64.to_radians().tan();
        // Film corner (0, 0) is top left: world -x, +y.
        let d = c.ray(0.0, 0.0).dir;
        let want = DVec3::new(-t, t, -1.0).normalize();
        assert!((d - want).length() < 1e-15, "{d}");
        // The centre looks at look_at.
        assert!((c.ray(0.5, 0.5).dir - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-15);
        // Pixel (0, j) is on the left, i.e. toward the red wall at x = 0.
        assert!(c.pixel_ray(0, 128, 0.5, 0.5).dir.x < 0.0);
        assert!(c.pixel_ray(128, 0, 0.5, 0.5).dir.y > 0.0, "row 0 is the top");
    }

    #[test]
    fn aspect_scales_the_horizontal_tangent() {
        let c = cam(320, 240);
        let t = 20f64.to_radians().tan();
        let d = c.ray(1.0, 0.5).dir;
        assert!((d.x / -d.z - t * 320.0 / 240.0).abs() < 1e-14);
        let d = c.ray(0.5, 1.0).dir;
        assert!((d.y / -d.z + t).abs() < 1e-14);
    }
}
