//! Range and consistency checks that serde cannot express. Every error names the JSON path.

use crate::error::SceneError;
use crate::types::*;
use std::collections::BTreeSet;
use std::path::Path;

struct SceneCheck<'a> {
    file: &'a Path,
    bands: usize,
}

impl SceneCheck<'_> {
    fn err(&self, at: impl Into<String>, msg: impl Into<String>) -> SceneError {
        SceneError::new(self.file, at, msg)
    }

    fn finite(&self, at: &str, v: f64) -> Result<(), SceneError> {
        if !v.is_finite() {
            return Err(self.err(at, format!("{v} is not a finite number")));
        }
        Ok(())
    }

    fn v3(&self, at: &str, v: &V3) -> Result<(), SceneError> {
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{at}[{i}]"), *x)?;
        }
        Ok(())
    }

    /// Checks a per-band value: right length, finite, in `[lo, hi]`.
    fn per_band(&self, at: &str, v: &PerBand, lo: f64, hi: f64, what: &str) -> Result<(), SceneError> {
        let check = |at: String, x: f64| -> Result<(), SceneError> {
            self.finite(&at, x)?;
            if x < lo || x > hi {
                let range = if hi.is_infinite() { format!("at least {lo}") } else { format!("in [{lo}, {hi}]") };
                return Err(self.err(at, format!("{what} must be {range}, got {x}")));
            }
            Ok(())
        };
        match v {
            PerBand::Uniform(x) => check(at.to_string(), *x),
            PerBand::Bands(xs) => {
                if xs.len() != self.bands {
                    return Err(self.err(at, format!("has {} values but the scene has {} bands: give one number for all bands or one per band", xs.len(), self.bands)));
                }
                for (i, x) in xs.iter().enumerate() {
                    check(format!("{at}[{i}]"), *x)?;
                }
                Ok(())
            }
        }
    }

    fn placement(&self, at: &str, p: &Placement) -> Result<(), SceneError> {
        self.v3(&format!("{at}.origin"), &p.origin)?;
        self.v3(&format!("{at}.x_axis"), &p.x_axis)?;
        self.v3(&format!("{at}.y_axis"), &p.y_axis)?;
        self.v3(&format!("{at}.z_axis"), &p.z_axis)?;
        if p.determinant().abs() < 1e-12 {
            return Err(self.err(at, "the axes are degenerate (determinant 0): give three independent axes"));
        }
        Ok(())
    }

    fn boxed(&self, at: &str, min: &V3, max: &V3) -> Result<(), SceneError> {
        self.v3(&format!("{at}.min"), min)?;
        self.v3(&format!("{at}.max"), max)?;
        for a in 0..3 {
            if max[a] <= min[a] {
                return Err(self.err(format!("{at}.max[{a}]"), format!("box has zero or negative size along {} (min {} >= max {}): make max greater than min", ["x", "y", "z"][a], min[a], max[a])));
            }
        }
        Ok(())
    }

    fn camera(&self, at: &str, c: &Camera) -> Result<(), SceneError> {
        self.v3(&format!("{at}.eye"), &c.eye)?;
        self.v3(&format!("{at}.look_at"), &c.look_at)?;
        self.v3(&format!("{at}.up"), &c.up)?;
        self.finite(&format!("{at}.vfov_deg"), c.vfov_deg)?;
        if !(c.vfov_deg > 0.0 && c.vfov_deg < 180.0) {
            return Err(self.err(format!("{at}.vfov_deg"), format!("field of view must be in (0, 180) degrees, got {}", c.vfov_deg)));
        }
        if c.width == 0 || c.height == 0 {
            return Err(self.err(format!("{at}.width"), "image width and height must be at least 1"));
        }
        let d: Vec<f64> = (0..3).map(|i| c.look_at[i] - c.eye[i]).collect();
        let dn = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if dn == 0.0 {
            return Err(self.err(format!("{at}.look_at"), "look_at equals eye: the view direction is undefined"));
        }
        let u = c.up;
        let cross = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]];
        let un = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        if un == 0.0 || (cross[0].powi(2) + cross[1].powi(2) + cross[2].powi(2)).sqrt() < 1e-9 * dn * un {
            return Err(self.err(format!("{at}.up"), "up is zero or parallel to the view direction"));
        }
        Ok(())
    }
}

/// Validates one camera of a camera path file.
pub(crate) fn validate_camera(file: &Path, at: &str, c: &Camera) -> Result<(), SceneError> {
    SceneCheck { file, bands: 1 }.camera(at, c)
}

pub(crate) fn validate(file: &Path, s: &Scene) -> Result<(), SceneError> {
    let cx = SceneCheck { file, bands: s.bands.len() };
    if s.bands.is_empty() {
        return Err(cx.err("bands", "a scene needs at least one band"));
    }
    let mut names = BTreeSet::new();
    for (i, b) in s.bands.iter().enumerate() {
        let at = format!("bands[{i}].name");
        if b.name.is_empty() || !b.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(cx.err(at, format!("band name {:?} must be non-empty ASCII letters, digits, '_' or '-' (it names files and EXR channels)", b.name)));
        }
        if !names.insert(&b.name) {
            return Err(cx.err(at, format!("band name {:?} is used twice", b.name)));
        }
        if let Some([lo, hi]) = b.wavelength_nm {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
                return Err(cx.err(format!("bands[{i}].wavelength_nm"), format!("wavelength range [{lo}, {hi}] must be positive and increasing")));
            }
        }
    }
    for (name, m) in &s.materials {
        cx.per_band(&format!("materials.{name}.reflectance"), &m.reflectance, 0.0, 1.0, "reflectance")?;
        cx.per_band(&format!("materials.{name}.emission"), &m.emission, 0.0, f64::INFINITY, "emission")?;
    }
    if s.surfaces.is_empty() {
        return Err(cx.err("surfaces", "a scene needs at least one surface"));
    }
    for (i, surf) in s.surfaces.iter().enumerate() {
        let at = format!("surfaces[{i}]");
        if !s.materials.contains_key(surf.material()) {
            let known: Vec<&String> = s.materials.keys().collect();
            return Err(cx.err(format!("{at}.material"), format!("unknown material {:?}; the scene defines {known:?}", surf.material())));
        }
        if let Some(h) = surf.patch_size() {
            cx.finite(&format!("{at}.patch_size"), h)?;
            if h <= 0.0 {
                return Err(cx.err(format!("{at}.patch_size"), format!("must be positive, got {h} (leave it out for discretisation.patch_size)")));
            }
        }
        match surf {
            Surface::Quad(QuadSurface { origin, edge_u, edge_v, .. }) => {
                cx.v3(&format!("{at}.origin"), origin)?;
                cx.v3(&format!("{at}.edge_u"), edge_u)?;
                cx.v3(&format!("{at}.edge_v"), edge_v)?;
                let (u, v) = (edge_u, edge_v);
                let c = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
                let area = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                if area <= 0.0 {
                    return Err(cx.err(format!("{at}.edge_v"), "edges are zero or parallel: the quad has zero area"));
                }
            }
            Surface::Box(BoxSurface { min, max, omit, .. }) => {
                cx.boxed(&at, min, max)?;
                let set: BTreeSet<_> = omit.iter().collect();
                if set.len() != omit.len() {
                    return Err(cx.err(format!("{at}.omit"), "a face is listed twice"));
                }
                if set.len() == 6 {
                    return Err(cx.err(format!("{at}.omit"), "every face is omitted: remove the box instead"));
                }
            }
            Surface::Obj(ObjSurface { file: f, placement, .. }) => {
                if f.is_empty() {
                    return Err(cx.err(format!("{at}.file"), "empty file name"));
                }
                cx.placement(&format!("{at}.placement"), placement)?;
            }
        }
    }
    for (i, m) in s.media.iter().enumerate() {
        let at = format!("media[{i}]");
        match m {
            Medium::Homogeneous(h @ HomogeneousMedium { min, max, kt, albedo, ka, ks, emission, radiance, .. }) => {
                cx.boxed(&at, min, max)?;
                match (kt, albedo, ka, ks) {
                    (Some(kt), Some(al), None, None) => {
                        cx.per_band(&format!("{at}.kt"), kt, 0.0, f64::INFINITY, "extinction Kt")?;
                        cx.per_band(&format!("{at}.albedo"), al, 0.0, 1.0, "albedo")?;
                    }
                    (None, None, Some(ka), Some(ks)) => {
                        cx.per_band(&format!("{at}.ka"), ka, 0.0, f64::INFINITY, "absorption Ka")?;
                        cx.per_band(&format!("{at}.ks"), ks, 0.0, f64::INFINITY, "scattering Ks")?;
                    }
                    _ => return Err(cx.err(at, "give either `kt` and `albedo`, or `ka` and `ks` (exactly one pair)")),
                }
                cx.per_band(&format!("{at}.emission"), emission, 0.0, f64::INFINITY, "emission")?;
                cx.per_band(&format!("{at}.radiance"), radiance, 0.0, f64::INFINITY, "radiance")?;
                if let Some((kt, al, _)) = h.coefficients(cx.bands) {
                    if let Some(b) = (0..cx.bands).find(|&b| radiance.get(b) > 0.0 && (1.0 - al[b]) * kt[b] <= 0.0) {
                        return Err(cx.err(
                            format!("{at}.radiance"),
                            format!("band {b}: the medium emits but absorbs nothing there (Ka = 0); zonal's zones emit in proportion to what they absorb (E = pi radiance / Ka): give it some absorption (an albedo below 1), or drop the radiance"),
                        ));
                    }
                }
            }
            Medium::Vdb(VdbMedium { file: f, placement, kt, albedo, emission, radiance, blackbody, vacuum_below, cycles_bounds, .. }) => {
                if f.is_empty() {
                    return Err(cx.err(format!("{at}.file"), "empty file name"));
                }
                cx.placement(&format!("{at}.placement"), placement)?;
                grid_scale(&cx, &format!("{at}.kt"), kt, f64::INFINITY, "Kt scale")?;
                grid_value(&cx, &format!("{at}.albedo"), albedo, 1.0, "albedo")?;
                grid_value(&cx, &format!("{at}.emission"), emission, f64::INFINITY, "emission")?;
                grid_value(&cx, &format!("{at}.radiance"), radiance, f64::INFINITY, "radiance")?;
                if let Some(bb) = blackbody {
                    let at = format!("{at}.blackbody");
                    if cx.bands != 3 {
                        return Err(cx.err(
                            &at,
                            format!("blackbody colours are linear Rec.709 R, G, B: the scene needs exactly 3 bands (R, G, B), it has {}", cx.bands),
                        ));
                    }
                    let t = &bb.temperature;
                    if t.grid.is_empty() {
                        return Err(cx.err(format!("{at}.temperature.grid"), "empty grid name"));
                    }
                    for (k, v) in [("offset", t.offset), ("scale", t.scale), ("above", t.above)] {
                        cx.finite(&format!("{at}.temperature.{k}"), v)?;
                    }
                    cx.finite(&format!("{at}.intensity"), bb.intensity)?;
                    if !(0.0..=1.0).contains(&bb.intensity) {
                        return Err(cx.err(format!("{at}.intensity"), format!("must be in [0, 1] (Cycles' Blackbody Intensity), got {}", bb.intensity)));
                    }
                    cx.per_band(&format!("{at}.tint"), &bb.tint, 0.0, f64::INFINITY, "tint")?;
                }
                cx.finite(&format!("{at}.vacuum_below"), *vacuum_below)?;
                if *vacuum_below < 0.0 {
                    return Err(cx.err(format!("{at}.vacuum_below"), "must be at least 0"));
                }
                if let Some(cb) = cycles_bounds {
                    let at = format!("{at}.cycles_bounds");
                    if cb.grids.is_empty() {
                        return Err(cx.err(format!("{at}.grids"), "is empty: name the grids whose voxels seed the bounds (Cycles: the attributes the shader reads, e.g. [{\"grid\": \"density\", \"above\": 1e-6}])"));
                    }
                    for (k, g) in cb.grids.iter().enumerate() {
                        if g.grid.is_empty() {
                            return Err(cx.err(format!("{at}.grids[{k}].grid"), "empty grid name"));
                        }
                        cx.finite(&format!("{at}.grids[{k}].above"), g.above)?;
                        if g.above < 0.0 {
                            return Err(cx.err(format!("{at}.grids[{k}].above"), format!("must be at least 0 (Cycles' clipping, the domain's Empty Space), got {}", g.above)));
                        }
                    }
                    if cb.padding > MAX_BOUNDS_PADDING {
                        return Err(cx.err(format!("{at}.padding"), format!("{} is more than {MAX_BOUNDS_PADDING} voxels (Cycles pads by 1 for Linear, 2 for Cubic interpolation)", cb.padding)));
                    }
                    cx.per_band(&format!("{at}.radiance"), &cb.radiance, 0.0, f64::INFINITY, "radiance")?;
                    if let Some(bb) = &cb.blackbody {
                        let at = format!("{at}.blackbody");
                        if cx.bands != 3 {
                            return Err(cx.err(&at, format!("blackbody colours are linear Rec.709 R, G, B: the scene needs exactly 3 bands (R, G, B), it has {}", cx.bands)));
                        }
                        cx.finite(&format!("{at}.temperature"), bb.temperature)?;
                        if bb.temperature < 0.0 {
                            return Err(cx.err(format!("{at}.temperature"), format!("must be at least 0 K, got {}", bb.temperature)));
                        }
                        cx.finite(&format!("{at}.intensity"), bb.intensity)?;
                        if !(0.0..=1.0).contains(&bb.intensity) {
                            return Err(cx.err(format!("{at}.intensity"), format!("must be in [0, 1] (Cycles' Blackbody Intensity), got {}", bb.intensity)));
                        }
                        cx.per_band(&format!("{at}.tint"), &bb.tint, 0.0, f64::INFINITY, "tint")?;
                    }
                    if cb.radiance.is_zero() && cb.blackbody.is_none() {
                        return Err(cx.err(format!("{at}.radiance"), "is 0 in every band and there is no blackbody: the bounds would emit nothing; give a radiance (or a blackbody) or drop cycles_bounds"));
                    }
                    if *vacuum_below <= 0.0 {
                        return Err(cx.err(
                            format!("{at}"),
                            "needs vacuum_below above 0: the empty voxels of the bounds are kept at vacuum_below so that they can absorb and emit (E = pi radiance / Ka); set vacuum_below (e.g. 1e-4)",
                        ));
                    }
                }
            }
        }
    }
    let d = &s.discretisation;
    let zone: Vec<(String, f64)> = match d.zone_size {
        crate::ZoneSize::Cube(h) => vec![("zone_size".into(), h)],
        crate::ZoneSize::Axes(v) => v.iter().enumerate().map(|(i, &x)| (format!("zone_size[{i}]"), x)).collect(),
    };
    for (name, v) in std::iter::once(("patch_size".to_string(), d.patch_size)).chain(zone) {
        cx.finite(&format!("discretisation.{name}"), v)?;
        if v <= 0.0 {
            return Err(cx.err(format!("discretisation.{name}"), format!("must be positive, got {v}")));
        }
    }
    cx.finite("discretisation.vacuum_kt", d.vacuum_kt)?;
    if d.vacuum_kt < 0.0 {
        return Err(cx.err("discretisation.vacuum_kt", "must be at least 0"));
    }
    if let Err((field, why)) = d.formfactors.check() {
        return Err(cx.err(format!("discretisation.formfactors.{field}"), why));
    }
    if !(d.solve.tolerance > 0.0 && d.solve.tolerance < 1.0) {
        return Err(cx.err("discretisation.solve.tolerance", format!("must be in (0, 1), got {}", d.solve.tolerance)));
    }
    if d.solve.max_iterations == 0 {
        return Err(cx.err("discretisation.solve.max_iterations", "must be at least 1"));
    }
    if d.render.samples_per_axis == Some(0) {
        return Err(cx.err("discretisation.render.samples_per_axis", "must be at least 1"));
    }
    if !(d.render.contrast_threshold > 0.0) {
        return Err(cx.err("discretisation.render.contrast_threshold", format!("must be above 0 (infinite turns it off), got {}", d.render.contrast_threshold)));
    }
    if d.render.samples() > 64 || d.render.edge_samples_per_axis > 64 {
        return Err(cx.err("discretisation.render.samples_per_axis", "samples_per_axis and edge_samples_per_axis must be at most 64 (4096 samples per pixel)"));
    }
    let k = &d.bake;
    for (field, v, hi) in [("surface_subdivisions", k.surface_subdivisions, 64), ("surface_samples", k.surface_samples, 65536), ("medium_subdivisions", k.medium_subdivisions, 16), ("medium_samples", k.medium_samples, 65536), ("refine", k.refine, 16)] {
        if v == 0 || v > hi {
            return Err(cx.err(&format!("discretisation.bake.{field}"), &format!("must be in 1..={hi}, got {v}")));
        }
    }
    if !(k.refine_tolerance.is_finite() && k.refine_tolerance > 0.0) {
        return Err(cx.err("discretisation.bake.refine_tolerance", "must be positive (a fraction, e.g. 0.05)"));
    }
    let r = &d.patch_refinement;
    if !(r.tolerance.is_finite() && r.tolerance >= 0.0) {
        return Err(cx.err("discretisation.patch_refinement.tolerance", format!("must be at least 0 (0 turns refinement off), got {}", r.tolerance)));
    }
    if r.levels > 10 {
        return Err(cx.err("discretisation.patch_refinement.levels", format!("must be at most 10 (each level halves a patch's edge), got {}", r.levels)));
    }
    if r.samples == 0 || r.samples > 4096 {
        return Err(cx.err("discretisation.patch_refinement.samples", format!("must be in 1..=4096, got {}", r.samples)));
    }
    if !(r.max_growth.is_finite() && r.max_growth >= 0.0) {
        return Err(cx.err("discretisation.patch_refinement.max_growth", format!("must be at least 0, got {}", r.max_growth)));
    }
    if d.render.light_samples == 0 || d.render.light_samples > 1024 {
        return Err(cx.err("discretisation.render.light_samples", "must be in 1..=1024"));
    }
    if d.render.medium_samples == 0 || d.render.medium_samples > 1024 {
        return Err(cx.err("discretisation.render.medium_samples", "must be in 1..=1024"));
    }
    if !(d.render.png_exposure.is_finite() && d.render.png_exposure > 0.0) {
        return Err(cx.err("discretisation.render.png_exposure", "must be positive"));
    }
    let mut view_names = BTreeSet::new();
    for (i, c) in s.cameras.iter().enumerate() {
        let at = format!("cameras[{i}]");
        cx.camera(&at, c)?;
        view_name(&cx, &format!("{at}.name"), &c.name, &mut view_names)?;
    }
    for (i, p) in s.camera_paths.iter().enumerate() {
        let at = format!("camera_paths[{i}]");
        view_name(&cx, &format!("{at}.name"), &p.name, &mut view_names)?;
        match (&p.frames, &p.file) {
            (Some(frames), None) => {
                if frames.is_empty() {
                    return Err(cx.err(format!("{at}.frames"), "a camera path needs at least one frame"));
                }
                for (j, c) in frames.iter().enumerate() {
                    cx.camera(&format!("{at}.frames[{j}]"), c)?;
                }
            }
            (None, Some(f)) if !f.is_empty() => {}
            _ => return Err(cx.err(at, "give exactly one of `frames` and `file`")),
        }
    }
    Ok(())
}

fn view_name<'a>(cx: &SceneCheck, at: &str, name: &'a str, seen: &mut BTreeSet<&'a str>) -> Result<(), SceneError> {
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.') || name.starts_with('.') {
        return Err(cx.err(at, format!("view name {name:?} must be non-empty ASCII letters, digits, '_', '-' or '.' (it names the image folder)")));
    }
    if !seen.insert(name) {
        return Err(cx.err(at, format!("view name {name:?} is used twice")));
    }
    Ok(())
}

fn grid_scale(cx: &SceneCheck, at: &str, g: &GridScale, hi: f64, what: &str) -> Result<(), SceneError> {
    if g.grid.is_empty() {
        return Err(cx.err(format!("{at}.grid"), "empty grid name"));
    }
    cx.per_band(&format!("{at}.scale"), &g.scale, 0.0, hi, what)
}

fn grid_value(cx: &SceneCheck, at: &str, g: &GridValue, hi: f64, what: &str) -> Result<(), SceneError> {
    match g {
        GridValue::Constant(v) => cx.per_band(at, v, 0.0, hi, what),
        GridValue::Grid(gs) => grid_scale(cx, at, gs, hi, what),
        GridValue::Grids(gs) => {
            if gs.grids.len() != cx.bands {
                return Err(cx.err(format!("{at}.grids"), format!("has {} grid names but the scene has {} bands: give one grid per band", gs.grids.len(), cx.bands)));
            }
            cx.per_band(&format!("{at}.scale"), &gs.scale, 0.0, hi, what)
        }
    }
}
