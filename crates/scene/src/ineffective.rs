//! Settings that do nothing. A scene can be valid and still ask for something that has no
//! effect: an emitting medium that does not absorb (a zone emits `4 Ka E V`, and albedo 1 means
//! `Ka = 0`), a medium whose extinction is 0, a material no surface uses, the hemi-cube's
//! resolution when the rays estimator runs. Each stage asks for the notes that concern it, logs
//! them as warnings and lists them under `left_out` in its report, so nothing is silently ignored.

use crate::{FormFactorMethod, GridValue, Medium, RenderMode, RenderSettings, Scene};

/// One setting that has no effect, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Ineffective {
    /// The scene field, e.g. `media[0].emission`.
    pub field: String,
    /// Why it does nothing, and what would make it count.
    pub why: String,
}

fn note(out: &mut Vec<Ineffective>, field: impl Into<String>, why: impl Into<String>) {
    out.push(Ineffective { field: field.into(), why: why.into() });
}

fn band_list(scene: &Scene, bands: &[usize]) -> String {
    bands.iter().map(|&b| scene.bands[b].name.as_str()).collect::<Vec<_>>().join(", ")
}

/// The notes of the voxelizer: media and materials.
pub fn for_voxelize(scene: &Scene) -> Vec<Ineffective> {
    let nb = scene.bands.len();
    let mut out = vec![];
    for (i, m) in scene.media.iter().enumerate() {
        let at = format!("media[{i}]");
        match m {
            Medium::Homogeneous(h) => {
                let Some((kt, al, em)) = h.coefficients(nb) else { continue };
                if kt.iter().all(|&k| k <= 0.0) {
                    note(&mut out, at, "its extinction Kt is 0 in every band: the medium is vacuum and makes no zones (give kt > 0, or remove it)");
                    continue;
                }
                let dead: Vec<usize> = (0..nb).filter(|&b| em[b] != 0.0 && (kt[b] <= 0.0 || al[b] >= 1.0)).collect();
                if !dead.is_empty() {
                    note(&mut out, format!("{at}.emission"), format!("band {}: a zone emits 4 Ka E V and this medium's absorption Ka is 0 there (albedo 1 or Kt 0), so the emission gives no light (lower the albedo to let it emit)", band_list(scene, &dead)));
                }
            }
            Medium::Vdb(v) => {
                let kt = v.kt.scale.resolve(nb);
                if kt.iter().all(|&k| k <= 0.0) {
                    note(&mut out, format!("{at}.kt.scale"), "it is 0 in every band: the medium is vacuum and makes no zones");
                    continue;
                }
                let albedo_one: Vec<usize> = match &v.albedo {
                    GridValue::Constant(a) => (0..nb).filter(|&b| a.get(b) >= 1.0).collect(),
                    _ => vec![],
                };
                let emits = |b: usize| match &v.emission {
                    GridValue::Constant(e) => e.get(b) != 0.0,
                    GridValue::Grid(g) => g.scale.get(b) != 0.0,
                    GridValue::Grids(g) => g.scale.get(b) != 0.0,
                };
                let dead: Vec<usize> = albedo_one.into_iter().filter(|&b| emits(b)).collect();
                if !dead.is_empty() {
                    note(&mut out, format!("{at}.emission"), format!("band {}: a zone emits 4 Ka E V and the albedo is 1 there (Ka = 0), so the emission gives no light (lower the albedo to let it emit)", band_list(scene, &dead)));
                }
            }
        }
    }
    for name in scene.materials.keys() {
        if !scene.surfaces.iter().any(|s| s.material() == name.as_str()) {
            note(&mut out, format!("materials.{name}"), "no surface uses it");
        }
    }
    let d = &scene.discretisation;
    let defaults = crate::Discretisation::default();
    if scene.media.is_empty() {
        if d.zone_size != defaults.zone_size {
            note(&mut out, "discretisation.zone_size", "the scene has no media: there are no zones");
        }
        if d.vacuum_kt != defaults.vacuum_kt {
            note(&mut out, "discretisation.vacuum_kt", "the scene has no media: there are no zones");
        }
    }
    out
}

/// The notes of the factors stage, for the estimator that runs (`method`, which the command line
/// may have chosen over the scene's).
pub fn for_formfactors(scene: &Scene, method: FormFactorMethod) -> Vec<Ineffective> {
    let f = &scene.discretisation.formfactors;
    let d = crate::FormFactorSettings::default();
    let mut out = vec![];
    match method {
        FormFactorMethod::Rays => {
            if f.hemicube_resolution != d.hemicube_resolution {
                note(&mut out, "discretisation.formfactors.hemicube_resolution", "the rays estimator runs (method \"rays\"): it is used only by method \"hemicube\"");
            }
        }
        FormFactorMethod::Hemicube => {
            if f.rays_per_element != d.rays_per_element {
                note(&mut out, "discretisation.formfactors.rays_per_element", "the hemi-cube runs (method \"hemicube\"): it is used only by method \"rays\"");
            }
            if f.seed != d.seed {
                note(&mut out, "discretisation.formfactors.seed", "the hemi-cube is deterministic (method \"hemicube\"): the seed is used only by method \"rays\"");
            }
        }
    }
    out
}

/// The notes of a factors run that stores dense rows (`exchange` `dense`, or `auto` resolved to
/// it): the hierarchy's settings do nothing there.
pub fn for_dense_exchange(scene: &Scene, why: &str) -> Vec<Ineffective> {
    let f = &scene.discretisation.formfactors;
    let d = crate::FormFactorSettings::default();
    let mut out = vec![];
    let why = format!("the factors are dense ({why}): it is used only by exchange \"hierarchical\"");
    if f.link_ratio != d.link_ratio {
        note(&mut out, "discretisation.formfactors.link_ratio", why.as_str());
    }
    if f.link_tolerance != d.link_tolerance {
        note(&mut out, "discretisation.formfactors.link_tolerance", why.as_str());
    }
    if f.cluster_cone_deg != d.cluster_cone_deg {
        note(&mut out, "discretisation.formfactors.cluster_cone_deg", why.as_str());
    }
    out
}

/// The notes of the render stage.
pub fn for_render(scene: &Scene) -> Vec<Ineffective> {
    let r: &RenderSettings = &scene.discretisation.render;
    let d = RenderSettings::default();
    let mut out = vec![];
    let at = "discretisation.render";
    if r.mode != RenderMode::Hybrid {
        for (field, set) in [("light_samples", r.light_samples != d.light_samples), ("medium_samples", r.medium_samples != d.medium_samples), ("seed", r.seed != d.seed)] {
            if set {
                note(&mut out, format!("{at}.{field}"), format!("mode {} is deterministic: it is used only by mode \"hybrid\"", serde_json::to_string(&r.mode).unwrap_or_default()));
            }
        }
    } else if scene.media.is_empty() && r.medium_samples != d.medium_samples {
        note(&mut out, format!("{at}.medium_samples"), "the scene has no media: there is no single scattering along camera rays");
    }
    if r.mode != RenderMode::Baked && scene.discretisation.bake != crate::BakeSettings::default() {
        note(&mut out, "discretisation.bake", format!("only the \"baked\" render mode reads the bake; this scene's mode is {}", serde_json::to_string(&r.mode).unwrap_or_default()));
    }
    let n = r.samples();
    if r.edge_samples_per_axis != 0 && r.edge_samples_per_axis <= n {
        note(&mut out, format!("{at}.edge_samples_per_axis"), format!("{} is not above samples_per_axis {n}: edge-aware sampling is off (give 0 to say so, or more than {n})", r.edge_samples_per_axis));
    }
    if r.mode != RenderMode::Baked && r.contrast_threshold != d.contrast_threshold {
        note(&mut out, format!("{at}.contrast_threshold"), format!("only the \"baked\" mode samples by contrast; this scene's mode is {}", serde_json::to_string(&r.mode).unwrap_or_default()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(extra: &str) -> Scene {
        let text = format!(
            r#"{{"bands": [{{"name": "R"}}, {{"name": "G"}}],
                "materials": {{"w": {{"reflectance": 0.5}}, "unused": {{"reflectance": 0.1}}}},
                "surfaces": [{{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}}]
                {extra}}}"#
        );
        crate::LoadedScene::from_str(std::path::Path::new("s.json"), &text).unwrap_or_else(|e| panic!("{e}")).scene
    }

    fn fields(v: &[Ineffective]) -> Vec<&str> {
        v.iter().map(|n| n.field.as_str()).collect()
    }

    #[test]
    fn a_medium_that_cannot_absorb_cannot_emit() {
        // Band R: albedo 1 -> Ka 0 -> no emission; band G: albedo 0.5 emits.
        let s = scene(r#", "media": [{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 1, "albedo": [1, 0.5], "emission": 3}]"#);
        let n = for_voxelize(&s);
        assert_eq!(fields(&n), ["media[0].emission", "materials.unused"]);
        assert!(n[0].why.contains("band R:") && !n[0].why.contains('G') && n[0].why.contains("4 Ka E V"), "{}", n[0].why);
        // Given as Ka and Ks: Ka 0 in both bands.
        let s = scene(r#", "media": [{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "ka": 0, "ks": 2, "emission": [1, 1]}]"#);
        assert!(for_voxelize(&s)[0].why.starts_with("band R, G:"));
        // Absorbing and emitting: nothing to say about the medium.
        let s = scene(r#", "media": [{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 1, "albedo": 0.5, "emission": 3}]"#);
        assert_eq!(fields(&for_voxelize(&s)), ["materials.unused"]);
        // Kt 0 everywhere: vacuum.
        let s = scene(r#", "media": [{"type": "homogeneous", "min": [0,0,0], "max": [1,1,1], "kt": 0, "albedo": 0.5}]"#);
        assert!(for_voxelize(&s)[0].why.contains("vacuum"));
    }

    #[test]
    fn settings_of_the_other_method_or_mode_are_named() {
        let s = scene(r#", "discretisation": {"zone_size": 0.2, "formfactors": {"hemicube_resolution": 64, "rays_per_element": 100},
                        "render": {"mode": "flat", "light_samples": 8, "edge_samples_per_axis": 2}}"#);
        assert_eq!(fields(&for_voxelize(&s)), ["materials.unused", "discretisation.zone_size"]);
        assert_eq!(fields(&for_formfactors(&s, FormFactorMethod::Rays)), ["discretisation.formfactors.hemicube_resolution"]);
        assert_eq!(fields(&for_formfactors(&s, FormFactorMethod::Hemicube)), ["discretisation.formfactors.rays_per_element"]);
        let r = for_render(&s);
        assert_eq!(fields(&r), ["discretisation.render.light_samples", "discretisation.render.edge_samples_per_axis"]);
        assert!(r[0].why.contains("mode \"flat\" is deterministic"), "{}", r[0].why);
        // The defaults say nothing.
        let s = scene("");
        assert!(for_formfactors(&s, FormFactorMethod::Rays).is_empty() && for_render(&s).is_empty());
    }
}

#[cfg(test)]
mod check_tests {
    /// One check for the estimator settings, which the scene's validation and the estimators share.
    #[test]
    fn formfactor_settings_have_one_check_with_the_field() {
        let ok = crate::FormFactorSettings::default();
        assert_eq!(ok.check(), Ok(()));
        let e = crate::FormFactorSettings { rays_per_element: 0, ..ok }.check().unwrap_err();
        assert_eq!(e.0, "rays_per_element");
        let e = crate::FormFactorSettings { hemicube_resolution: crate::MIN_HEMICUBE_RESOLUTION - 1, ..ok }.check().unwrap_err();
        assert_eq!(e, ("hemicube_resolution", "must be at least 2 (default 128)".to_string()));
        assert!(crate::FormFactorSettings { hemicube_resolution: crate::MIN_HEMICUBE_RESOLUTION, ..ok }.check().is_ok());
        // The scene's validation names the full path.
        let text = r#"{"bands": [{"name": "R"}], "materials": {"w": {"reflectance": 0.5}},
            "surfaces": [{"type": "quad", "origin": [0,0,0], "edge_u": [1,0,0], "edge_v": [0,1,0], "material": "w"}],
            "discretisation": {"formfactors": {"rays_per_element": 0}}}"#;
        let err = crate::LoadedScene::from_str(std::path::Path::new("s.json"), text).err().unwrap().to_string();
        assert!(err.contains("discretisation.formfactors.rays_per_element") && err.contains("at least 1"), "{err}");
    }
}
