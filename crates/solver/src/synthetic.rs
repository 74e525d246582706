//! Synthetic, exactly conserving, symmetric systems for tests and benchmarks: a cube of side
//! `size` whose six walls are split into `patch_side^2` patches each and whose inside is a
//! medium of `zone_side^3` cubic zones with extinction `Kt = kt_l / size`.
//!
//! The exchange areas are the point-to-point kernels of docs/model.md section 2 between element centres,
//! attenuated by `exp(-Kt * gap)` where the gap leaves out the two elements' own half-sizes (so
//! neighbours stay coupled however thick the medium), with a zone self term
//! `4 Kt V (1 - (1 - exp(-t)) / t)`, `t = Kt * cell` (0 when thin, `4 Kt V` when thick). Then
//! each row's weight is *defined* as its f64 sum, so the f64 matrix conserves exactly and is
//! symmetric by construction; the f32 copy carries the rounding a real factors file carries.
//! Every entry scales as `size^2`, so a change of scale leaves the solution unchanged.
//!
//! Not a form-factor estimator (the kernels are crude near the walls); only a system with the
//! structure, the stiffness and the scale of real ones.

/// A synthetic exchange system.
#[derive(Clone, Debug)]
pub struct Synthetic {
    /// Number of patches (elements `0..patches`); the rest are zones.
    pub patches: usize,
    /// N.
    pub n: usize,
    /// G in f64, exactly conserving.
    pub g64: Vec<f64>,
    /// G rounded to f32, as a factors file stores it.
    pub g: Vec<f32>,
    /// Row weights (the f64 row sums plus escape).
    pub weight: Vec<f64>,
    /// Escape areas (nonzero only with an open face).
    pub escape: Vec<f64>,
}

struct El {
    c: [f64; 3],
    /// Unit normal for a patch; `None` for a zone.
    normal: Option<[f64; 3]>,
    /// Area (patch) or volume (zone).
    size: f64,
    half: f64,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dotv(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The closed (or, with `open_front`, front-open) box; see the module notes.
pub fn closed_box(patch_side: usize, zone_side: usize, kt_l: f64, size: f64, open_front: bool) -> Synthetic {
    let l = size;
    let kt = kt_l / l;
    let mut els = vec![];
    let ps = patch_side as f64;
    let mut front = vec![];
    // Six faces: axis a, at 0 (normal +a) or l (normal -a).
    for a in 0..3 {
        for side in 0..2 {
            for u in 0..patch_side {
                for v in 0..patch_side {
                    let mut c = [0.0; 3];
                    let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
                    c[a] = if side == 0 { 0.0 } else { l };
                    c[b1] = (u as f64 + 0.5) * l / ps;
                    c[b2] = (v as f64 + 0.5) * l / ps;
                    let mut nrm = [0.0; 3];
                    nrm[a] = if side == 0 { 1.0 } else { -1.0 };
                    front.push(a == 2 && side == 1);
                    els.push(El { c, normal: Some(nrm), size: (l / ps) * (l / ps), half: 0.5 * l / ps });
                }
            }
        }
    }
    let patches_all = els.len();
    let zs = zone_side as f64;
    let cell = l / zs;
    for x in 0..zone_side {
        for y in 0..zone_side {
            for z in 0..zone_side {
                let c = [(x as f64 + 0.5) * cell, (y as f64 + 0.5) * cell, (z as f64 + 0.5) * cell];
                front.push(false);
                els.push(El { c, normal: None, size: cell * cell * cell, half: 0.5 * cell });
            }
        }
    }
    let nall = els.len();
    let pi = std::f64::consts::PI;
    let mut g = vec![0.0f64; nall * nall];
    for i in 0..nall {
        for j in i + 1..nall {
            let (a, b) = (&els[i], &els[j]);
            let d = sub(b.c, a.c);
            let r2 = dotv(d, d);
            let r = r2.sqrt();
            let tau = (-kt * (r - a.half - b.half).max(0.0)).exp();
            // Geometric factor of each end: cos for a patch (0 when facing away), Kt for a zone.
            let end = |e: &El, dir: [f64; 3]| match e.normal {
                Some(nrm) => (dotv(nrm, dir) / r).max(0.0),
                None => kt,
            };
            let v = a.size * b.size * end(a, d) * end(b, sub([0.0; 3], d)) * tau / (pi * r2);
            g[i * nall + j] = v;
            g[j * nall + i] = v;
        }
        if els[i].normal.is_none() {
            let t = kt * cell;
            // 1 - (1 - e^-t)/t without cancellation for small t.
            let keep = if t < 1e-4 { t / 2.0 - t * t / 6.0 } else { 1.0 - (-(-t).exp_m1()) / t };
            g[i * nall + i] = 4.0 * kt * els[i].size * keep;
        }
    }
    // Keep every element but the front face's patches when open; their exchange escapes.
    let keep: Vec<usize> = (0..nall).filter(|&i| !(open_front && front[i])).collect();
    let n = keep.len();
    let patches = keep.iter().filter(|&&i| i < patches_all).count();
    let mut g64 = vec![0.0; n * n];
    let (mut weight, mut escape) = (vec![0.0; n], vec![0.0; n]);
    for (p, &i) in keep.iter().enumerate() {
        let mut sum = 0.0;
        for (q, &j) in keep.iter().enumerate() {
            g64[p * n + q] = g[i * nall + j];
            sum += g[i * nall + j];
        }
        let esc: f64 = (0..nall).filter(|&j| open_front && front[j]).map(|j| g[i * nall + j]).sum();
        escape[p] = esc;
        weight[p] = sum + esc;
    }
    let g32 = g64.iter().map(|&v| v as f32).collect();
    Synthetic { patches, n, g64, g: g32, weight, escape }
}

impl Synthetic {
    /// The exchange matrix over the f32 copy.
    pub fn exchange(&self) -> crate::Exchange<'_> {
        crate::Exchange { n: self.n, g: &self.g, blocks: None, weight: &self.weight, escape: &self.escape }
    }
    /// The isothermal check's materials: reflectance `rho` and emission `(1 - rho) eb` on every
    /// patch, albedo `om` and emission `eb` in every zone; the exact solution of a closed box is
    /// `B = eb` everywhere.
    pub fn isothermal(&self, rho: f64, om: f64, eb: f64) -> crate::BandInput {
        let reflect = (0..self.n).map(|i| if i < self.patches { rho } else { om }).collect();
        let emission = (0..self.n).map(|i| if i < self.patches { (1.0 - rho) * eb } else { eb }).collect();
        crate::BandInput::new(self.patches, reflect, emission).expect("valid materials")
    }
}
