//! Closed-form results the tracer and the zonal pipeline are checked against.

/// van de Hulst's slab (Multiple Light Scattering, 1980, table for isotropic scattering): optical
/// thickness 1, albedo 1, collimated normal incidence: total reflectance.
pub const VAN_DE_HULST_R: f64 = 0.34133;
/// The same slab's total transmittance (direct `exp(-1)` included).
pub const VAN_DE_HULST_T: f64 = 0.65867;

pub use zonal_core::special::expint;

/// Hemispherical emissivity of an isothermal, non-scattering, infinite slab of optical thickness
/// `tau`: the flux leaving one face per unit area over `Eb` is `1 - 2 E_3(tau)`.
pub fn slab_emissivity(tau: f64) -> f64 {
    1.0 - 2.0 * expint(3, tau)
}

/// Radiance leaving an isothermal, non-scattering medium along a path of optical depth `tau`:
/// `(E / pi) (1 - exp(-tau))`.
pub fn emitting_path_radiance(e: f64, tau: f64) -> f64 {
    e / std::f64::consts::PI * (1.0 - (-tau).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_emissivity_limits() {
        assert!(slab_emissivity(0.0).abs() < 1e-15);
        assert!((slab_emissivity(50.0) - 1.0).abs() < 1e-15);
        // Thin slab: 1 - 2 E3(tau) ~ 2 tau.
        assert!((slab_emissivity(1e-6) / 2e-6 - 1.0).abs() < 1e-4);
    }
}
