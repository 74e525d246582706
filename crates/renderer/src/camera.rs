//! The pinhole camera is zonal-image's ([`zonal_image::camera`]), shared with the Monte Carlo
//! reference so that their images compare pixel for pixel; the renderer's tests keep their
//! Cornell camera here.

pub use zonal_image::camera::PinholeCamera;

#[cfg(test)]
pub(crate) mod tests {
    use zonal_scene::Camera;

    pub(crate) fn cornell() -> Camera {
        Camera { name: "main".into(), eye: [0.5, 0.5, 2.2], look_at: [0.5, 0.5, 0.5], up: [0.0, 1.0, 0.0], vfov_deg: 40.0, width: 256, height: 256 }
    }
}
