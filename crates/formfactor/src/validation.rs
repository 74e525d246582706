//! Physics tests of both estimators against exact or independent results.
//!
//! Every tolerance is stated with its reason. The `rays` tolerances are the 1e-3 relative
//! at default settings (4096 rays per element); a single pair of unit squares would need far more
//! rays than that, so the squares are split into 8 x 8 patches (4096 rays from each) and the
//! factor is the sum over patch pairs, as a real scene discretised at `patch_size` is.

use crate::analytic::{self, gauss_legendre, integrate};
use crate::{compute, smooth::smooth, Method, RawRows, Settings};
use zonal_core::{DVec3, Elements, ZoneGrid, NO_VERTEX, VACUUM};

/// Builds element sets by hand.
pub(crate) struct Builder {
    pub e: Elements,
}

impl Builder {
    pub fn new(bands: usize) -> Self {
        Builder { e: Elements { bands: (0..bands).map(|b| format!("b{b}")).collect(), ..Default::default() } }
    }
    /// Adds the parallelogram `o + s eu + t ev` split into `nu x nv` patches, front = `eu x ev`.
    pub fn quads(&mut self, o: DVec3, eu: DVec3, ev: DVec3, nu: usize, nv: usize) -> std::ops::Range<usize> {
        let start = self.e.patch_count();
        let normal = eu.cross(ev).normalize();
        for j in 0..nv {
            for i in 0..nu {
                let p = |a: usize, b: usize| o + eu * ((i + a) as f64 / nu as f64) + ev * ((j + b) as f64 / nv as f64);
                let c = [p(0, 0), p(1, 0), p(1, 1), p(0, 1)];
                self.patch(&c, normal);
            }
        }
        start..self.e.patch_count()
    }
    /// Adds one patch (3 or 4 corners, counter-clockwise about `normal`).
    pub fn patch(&mut self, c: &[DVec3], normal: DVec3) {
        let base = self.e.vertices.len() as u32;
        let mut pv = [NO_VERTEX; 4];
        for (k, v) in c.iter().enumerate() {
            self.e.vertices.push(v.to_array());
            pv[k] = base + k as u32;
        }
        let area = if c.len() == 4 { 0.5 * ((c[2] - c[0]).cross(c[3] - c[1])).length() } else { 0.5 * (c[1] - c[0]).cross(c[2] - c[0]).length() };
        let centroid = c.iter().copied().sum::<DVec3>() / c.len() as f64;
        let nb = self.e.band_count();
        self.e.patch_vertices.push(pv);
        self.e.patch_area.push(area);
        self.e.patch_normal.push(normal.to_array());
        self.e.patch_centroid.push(centroid.to_array());
        self.e.patch_surface.push(0);
        self.e.patch_reflectance.extend(std::iter::repeat_n(0.5, nb));
        self.e.patch_emission.extend(std::iter::repeat_n(0.0, nb));
    }
    /// Fills the grid with zones of extinction `kt[band]`.
    pub fn medium(&mut self, grid: ZoneGrid, kt: &[f64]) {
        let nb = self.e.band_count();
        assert_eq!(kt.len(), nb);
        self.e.grid = Some(grid);
        self.e.cell_zone = vec![VACUUM; grid.cell_count()];
        for c in 0..grid.cell_count() {
            self.e.cell_zone[c] = self.e.zone_cell.len() as u32;
            self.e.zone_cell.push(c as u32);
            self.e.zone_kt.extend_from_slice(kt);
            self.e.zone_albedo.extend(std::iter::repeat_n(0.5, nb));
            self.e.zone_emission.extend(std::iter::repeat_n(0.0, nb));
            self.e.zone_volume.push(grid.cell_volume());
        }
    }
    /// The six inward faces of the box `[0, l]^3`, `k x k` patches each.
    pub fn closed_box(&mut self, l: f64, k: usize) -> Vec<std::ops::Range<usize>> {
        let (x, y, z) = (DVec3::X * l, DVec3::Y * l, DVec3::Z * l);
        vec![
            self.quads(DVec3::ZERO, x, y, k, k), // z = 0, facing +z
            self.quads(z, y, x, k, k),           // z = l, facing -z
            self.quads(DVec3::ZERO, z, x, k, k), // y = 0, facing +y
            self.quads(y, x, z, k, k),           // y = l, facing -y
            self.quads(DVec3::ZERO, y, z, k, k), // x = 0, facing +x
            self.quads(x, z, y, k, k),           // x = l, facing -x
        ]
    }
}

pub(crate) fn run(e: &Elements, s: &Settings) -> RawRows {
    let (mut f, _) = compute(e, s, 0..e.element_count(), &|_| {}).expect("valid elements");
    smooth(&mut f);
    f
}

/// Sum of `G` over a block of rows and columns, in f64.
pub(crate) fn block(f: &RawRows, m: usize, a: std::ops::Range<usize>, b: std::ops::Range<usize>) -> f64 {
    a.map(|i| b.clone().map(|j| f.row(m, i)[j] as f64).sum::<f64>()).sum()
}

fn rays() -> Settings {
    Settings::default()
}

fn parallel_squares(d: f64, k: usize, bands: usize) -> (Elements, std::ops::Range<usize>, std::ops::Range<usize>) {
    let mut b = Builder::new(bands);
    let lo = b.quads(DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
    let hi = b.quads(DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, k, k);
    (b.e, lo, hi)
}

/// Parallel unit squares at d = 0.5 (16 x 16 patches) and d = 2 (24 x 24), seed 0; d = 1 is the
/// seeds test below. The relative error of the smoothed factor has a standard deviation over
/// seeds, measured over 16 seeds (`cargo run --release -p zonal-formfactor --example spread --
/// p05 16 16`, `p2 24 16`), of 1.4e-4 and 2.6e-4: 1e-3 is 7 and 3.8 of them, so the test does not
/// depend on a lucky seed. d = 2 needs the finer patches: its factor is small (0.069), so the
/// same per-ray error is larger relative to it (16 x 16 patches: 5.1e-4).
#[test]
fn rays_parallel_squares_within_1e3() {
    for (d, exact, k) in [(0.5, 0.415253, 16), (2.0, 0.068590, 24)] {
        let (e, lo, hi) = parallel_squares(d, k, 1);
        let f = run(&e, &rays());
        let got = block(&f, 0, lo, hi);
        let rel = (got / exact - 1.0).abs();
        assert!(rel < 1e-3, "d = {d}: F = {got}, exact {exact}, relative error {rel:.2e}");
        assert!((analytic::parallel_rectangles(1.0, 1.0, d) - exact).abs() < 5e-7);
    }
}

/// Parallel unit squares at d = 1 (F = 0.199825), 16 x 16 patches, default settings, seeds 0..4:
/// every seed within 1e-3, and their mean within 4 standard errors (from the seeds' own spread)
/// of the exact value. This is the test for a bias: an earlier version saw four seeds all near
/// +5e-4 and suspected one; over 48 seeds (`examples/spread.rs`; per-row errors against each
/// patch's exact factor by the contour integral) the mean is +2.6e-5 +- 3.4e-5 relative, and at
/// d = 0.5 -2.6e-5 +- 2.0e-5: no bias; the four were chance (their spread, 3.1e-4 a seed measured
/// over 16 seeds, made +5e-4 a 1.6-sigma value each, and with the direction net paired at random
/// with the position net, as then, 3.6e-4). The spread itself is checked too (below 6.2e-4, twice
/// the measured value: a sample of 4 can be 2 x off with probability well below 1 %), so a
/// sampler that lost its stratification would fail here before it failed the 1e-3 bound.
#[test]
fn rays_parallel_squares_unbiased_over_seeds() {
    let exact = 0.199825;
    let (e, lo, hi) = parallel_squares(1.0, 16, 1);
    let errs: Vec<f64> = (0..4)
        .map(|seed| {
            let f = run(&e, &Settings { seed, ..rays() });
            let rel = block(&f, 0, lo.clone(), hi.clone()) / exact - 1.0;
            assert!(rel.abs() < 1e-3, "seed {seed}: relative error {rel:.2e}");
            rel
        })
        .collect();
    let n = errs.len() as f64;
    let mean = errs.iter().sum::<f64>() / n;
    let sd = (errs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(mean.abs() < 4.0 * sd / n.sqrt(), "mean relative error {mean:.2e} over seeds {errs:?}: a bias (sd {sd:.2e})");
    assert!(sd < 6.2e-4, "spread over seeds {sd:.2e} ({errs:?}), measured 3.1e-4");
}

/// Perpendicular unit squares sharing an edge, 16 x 16 patches each, seed 0. Standard deviation
/// over 16 seeds 2.1e-4 relative (`examples/spread.rs perp 16 16`): 1e-3 is 4.8 of them.
#[test]
fn rays_perpendicular_squares_within_1e3() {
    let mut b = Builder::new(1);
    let floor = b.quads(DVec3::ZERO, DVec3::X, DVec3::Y, 16, 16);
    let wall = b.quads(DVec3::ZERO, DVec3::Y, DVec3::Z, 16, 16);
    let f = run(&b.e, &rays());
    let got = block(&f, 0, floor, wall);
    let exact = 0.200044;
    assert!((got / exact - 1.0).abs() < 1e-3, "F = {got}, exact {exact}");
}

/// A regular `k`-gon of circumradius 1 at height `z` cut into `rings` rings of equal area (radii
/// `sqrt(r / rings)` of the polygon): the inner ring a fan of `k` triangles, the others `k`
/// trapezoids each, so that the patches tile the polygon exactly.
fn polygon_rings(b: &mut Builder, k: usize, rings: usize, z: f64, up: bool) -> std::ops::Range<usize> {
    let start = b.e.patch_count();
    let n = if up { DVec3::Z } else { -DVec3::Z };
    let p = |i: usize, r: f64| {
        let a = std::f64::consts::TAU * (i % k) as f64 / k as f64;
        DVec3::new(r * a.cos(), r * a.sin(), z)
    };
    for ring in 0..rings {
        let (r0, r1) = ((ring as f64 / rings as f64).sqrt(), ((ring + 1) as f64 / rings as f64).sqrt());
        for i in 0..k {
            let mut c = if ring == 0 { vec![DVec3::new(0.0, 0.0, z), p(i, r1), p(i + 1, r1)] } else { vec![p(i, r0), p(i + 1, r0), p(i + 1, r1), p(i, r1)] };
            if !up {
                c.reverse();
            }
            b.patch(&c, n);
        }
    }
    start..b.e.patch_count()
}

/// Coaxial disks r = h: the disks are regular 64-gons, each cut into 4 rings of equal area (a fan
/// of 64 triangles inside, 3 x 64 trapezoids around it). The rays are compared with the
/// polygons' own exact factor (double contour integral, error < 1e-12), and that with the disks'
/// closed form (0.381966): an inscribed 64-gon has 0.16 % less area, and its factor is 4.2e-4
/// relative below the disk's; that difference is the geometry's, not the estimator's.
///
/// Why rings: a fan of 64 sliver triangles, each spanning the whole radius (= h), is the worst
/// case for the position-direction interaction (the outline of the other disk moves across the
/// sky as the start point moves along the sliver). With the direction net paired at random with
/// the position net (as an earlier sampler did) the fan's error was 2.4e-3 (sd over 8 seeds; 3.3e-3
/// at seed 0); with joint Sobol' points 5.0e-4, still too close to 1e-3 for 128 rows; the rings
/// (512 rows): 1.4e-4 over 16 seeds (`examples/spread.rs disk 64 16 4096 4`), 1e-3 is 7 of them.
/// The triangles' areas are exact (the polygon's area is their sum, checked).
#[test]
fn rays_coaxial_disks_within_1e3_of_the_polygons_exact_factor() {
    let k = 64;
    let mut b = Builder::new(1);
    let lo = polygon_rings(&mut b, k, 4, 0.0, true);
    let hi = polygon_rings(&mut b, k, 4, 1.0, false);
    let area: f64 = lo.clone().map(|i| b.e.patch_area[i]).sum();
    assert!((area / (0.5 * k as f64 * (std::f64::consts::TAU / k as f64).sin()) - 1.0).abs() < 1e-12, "{area}");
    let poly = |z: f64, up: bool| analytic::regular_polygon(k, z, up);
    let exact_poly = analytic::polygon_exchange_area(&poly(0.0, true), &poly(1.0, false), 8) / area;
    let disk = analytic::coaxial_disks(1.0, 1.0, 1.0);
    assert!((disk - 0.381966).abs() < 5e-7);
    let geo = exact_poly / disk - 1.0;
    assert!(geo.abs() < 1e-3 && geo < 0.0, "64-gon vs disk: {geo:.2e}");
    let f = run(&b.e, &rays());
    let got = block(&f, 0, lo, hi) / area;
    let rel = (got / exact_poly - 1.0).abs();
    assert!(rel < 1e-3, "F = {got}, polygon exact {exact_poly}, disk {disk}, relative error {rel:.2e}");
}

#[test]
fn closed_empty_box_rows_sum_to_one() {
    let mut b = Builder::new(1);
    b.closed_box(1.0, 4);
    let f = run(&b.e, &rays());
    for i in 0..f.n() {
        let s: f64 = f.row(0, i).iter().map(|&x| x as f64).sum();
        assert_eq!(f.escape[i], 0.0, "row {i} leaks");
        assert!((s / f.weight[i] - 1.0).abs() < 1e-6, "row {i}: {}", s / f.weight[i]);
    }
    let (max, _) = f.row_sum_defects();
    assert!(max < 1e-6);
}

/// `int int_{[0,1]^2 x [0,1]^2} k(r) cos cos / (pi r^2)` for two directly opposed unit squares at
/// distance `d`, reduced by the symmetry of the kernel to `4 int_0^1 int_0^1 (1-u)(1-v) k(r) d^2 /
/// (pi r^4) du dv`, `r^2 = u^2 + v^2 + d^2`: an analytic integrand, 4 x 24-point Gauss per axis
/// (error < 1e-13 for the kernels used).
pub(crate) fn opposed_squares_integral(d: f64, k: impl Fn(f64) -> f64) -> f64 {
    let rule = gauss_legendre(24);
    4.0 * integrate(0.0, 1.0, 4, &rule, |u| {
        integrate(0.0, 1.0, 4, &rule, |v| {
            let r2 = u * u + v * v + d * d;
            (1.0 - u) * (1.0 - v) * k(r2.sqrt()) * d * d / (std::f64::consts::PI * r2 * r2)
        })
    })
}

/// A homogeneous non-scattering medium between two parallel unit plates at distance 1, in a
/// 4 x 4 x 4 zone grid, with two bands of different Kt (so two matrices): the plate-to-plate
/// exchange area against `int int exp(-Kt r) cos cos / (pi r^2)` integrated independently. The
/// 2 E3(Kt d) of infinite plates is checked as the limit of the same integral.
#[test]
fn rays_medium_between_plates_matches_transmittance_integral() {
    let (mut e, lo, hi) = parallel_squares(1.0, 8, 2);
    let mut b = Builder { e: std::mem::take(&mut e) };
    let kts = [1.0, 0.1];
    b.medium(ZoneGrid { origin: [0.0; 3], cell: [0.25; 3], dims: [4, 4, 4] }, &kts);
    let f = run(&b.e, &rays());
    assert_eq!(f.matrices, 2);
    for (m, kt) in kts.iter().enumerate() {
        let exact = opposed_squares_integral(1.0, |r| (-kt * r).exp());
        let got = block(&f, m, lo.clone(), hi.clone());
        let rel = (got / exact - 1.0).abs();
        assert!(rel < 1e-3, "Kt = {kt}: SiSj = {got}, integral {exact}, relative error {rel:.2e}");
    }
    let (max, _) = f.row_sum_defects();
    assert!(max < 1e-6, "{max}");
    // The integrator itself: Kt = 0 gives the catalogue value; plates 40 x larger than their gap
    // approach the infinite-plate 2 E3(Kt d) (edge loss about 1/40 relative).
    assert!((opposed_squares_integral(1.0, |_| 1.0) - analytic::parallel_rectangles(1.0, 1.0, 1.0)).abs() < 1e-12);
    let big = opposed_squares_integral(1.0 / 40.0, |r| (-40.0 * r).exp()); // unit plates at d = 1/40, Kt d = 1
    let inf = 2.0 * analytic::expint_e(3, 1.0);
    assert!((big / inf - 1.0).abs() < 2.0 / 40.0 && big < inf, "{big} vs {inf}");
}

/// `1 - exp(-x)` over `x` and its first moment, without cancellation:
/// `g1(x) = 1 - (1 - e^-x) / x`, `g2(x) = 1/2 - (1 - e^-x (1 + x)) / x^2`.
fn g12(x: f64) -> (f64, f64) {
    if x < 0.5 {
        let (mut g1, mut g2) = (0.0, 0.0);
        let mut fact = 1.0; // n!
        let mut xp = 1.0; // x^(n-2)
        for n in 2..40u32 {
            fact *= n as f64;
            let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
            g1 += sign * xp * x / fact;
            if n >= 3 {
                g2 -= sign * (n - 1) as f64 * xp / fact;
            }
            xp *= x;
        }
        (g1, g2)
    } else {
        let em = (-x).exp();
        (1.0 - (1.0 - em) / x, 0.5 - (1.0 - em * (1.0 + x)) / (x * x))
    }
}

/// Exchange area `VkSj` between a cubic zone `[0, L]^3` of extinction `kt` and one of its faces,
/// by reciprocity the part of the face's cosine-distributed emission absorbed in the cube:
/// `int_face int_(other faces) (1 - exp(-kt r)) cos cos / (pi r^2)`. The opposite face is the
/// 2D integral of [`opposed_squares_integral`]; each of the four adjacent faces is reduced, with
/// `u` along the common edge and polar coordinates, to a 2D integral of smooth pieces whose inner
/// radial integral is done in closed form ([`g12`]).
fn cube_zone_to_face(l: f64, kt: f64) -> f64 {
    let k = |r: f64| -(-kt * r).exp_m1();
    // Opposite face (scaled from the unit square).
    let opp = l * l * opposed_squares_integral(1.0, |r| k(r * l));
    // Adjacent face: (2/pi) int_phi cos sin int_alpha cos^3 [L S g1(kt S) - sin(alpha) S^2 g2(kt S)]
    // with S(alpha, phi) = min(L / sin alpha, rho(phi) / cos alpha), rho = L / max(cos, sin).
    let rule = gauss_legendre(32);
    let inner = |phi: f64| {
        let rho = l / phi.cos().max(phi.sin());
        let a_star = (l / rho).atan();
        let f = |alpha: f64| {
            let (sa, ca) = alpha.sin_cos();
            let s = if alpha < a_star { rho / ca } else { l / sa };
            let (g1, g2) = g12(kt * s);
            ca.powi(3) * (l * s * g1 - sa * s * s * g2)
        };
        integrate(0.0, a_star, 4, &rule, f) + integrate(a_star, std::f64::consts::FRAC_PI_2, 4, &rule, f)
    };
    let q = std::f64::consts::FRAC_PI_4;
    let adj = 2.0 / std::f64::consts::PI * (integrate(0.0, q, 4, &rule, |p| p.cos() * p.sin() * inner(p)) + integrate(q, 2.0 * q, 4, &rule, |p| p.cos() * p.sin() * inner(p)));
    opp + 4.0 * adj
}

#[test]
fn cube_integral_reproduces_the_catalogue_when_opaque() {
    // k = 1 everywhere (infinitely thick): the face's whole emission, A (F_opp + 4 F_adj) = A.
    let thick = cube_zone_to_face(1.0, 1e12);
    assert!((thick - 1.0).abs() < 1e-9, "{thick}");
    // Thin: sum over 6 faces = 4 Kt V (mean chord 4V/S).
    let thin = cube_zone_to_face(2.0, 1e-9);
    assert!((6.0 * thin / (4.0 * 1e-9 * 8.0) - 1.0).abs() < 1e-9, "{thin}");
    let (g1, g2) = g12(0.4999);
    let (h1, h2) = g12(0.5001);
    assert!((g1 - h1).abs() < 1e-4 && (g2 - h2).abs() < 1e-4);
}

/// One cubic zone inside a closed black box, Kt L from 1e-6 to 1e4: the zone's row sums to 4 Kt V
/// (self term plus face factors) to 1e-6, and each zone-to-face factor matches the independent
/// integral within 1e-2 relative. That tolerance is statistical: the smoothed factor is carried
/// by the face patches' rows (9 x 4096 rays a face, each depositing `1 - exp(-Kt l)` over a chord
/// `l` that varies from 0 to sqrt(3) L), whose measured error was about 3.5e-3 rms over faces
/// (up to 4.5e-3) when the start points and directions were paired at random; with joint Sobol'
/// points the spread of those rows over seeds is 1.1e-4 at Kt L = 1 and 4e-5 at 10
/// (`examples/spread.rs cube 3 16 4096`); the bound is left at 1e-2 for the zone rows' share.
#[test]
fn rays_cubic_zone_in_black_box() {
    for ktl in [1e-6, 1e-3, 0.1, 1.0, 10.0, 1e4] {
        let mut b = Builder::new(1);
        let faces = b.closed_box(1.0, 3);
        b.medium(ZoneGrid { origin: [0.0; 3], cell: [1.0; 3], dims: [1, 1, 1] }, &[ktl]);
        let f = run(&b.e, &rays());
        let zk = b.e.patch_count();
        let w = 4.0 * ktl;
        assert_eq!(f.weight[zk], w);
        let row: f64 = f.row(0, zk).iter().map(|&x| x as f64).sum();
        assert_eq!(f.escape[zk], 0.0);
        assert!((row / w - 1.0).abs() < 1e-6, "Kt L = {ktl}: zone row / 4KtV = {}", row / w);
        let exact = cube_zone_to_face(1.0, ktl);
        for (fi, face) in faces.iter().enumerate() {
            let got = block(&f, 0, zk..zk + 1, face.clone());
            let rel = (got / exact - 1.0).abs();
            assert!(rel < 1e-2, "Kt L = {ktl}, face {fi}: VkSj = {got:e}, integral {exact:e}, relative {rel:.2e}");
        }
        let self_term = f.row(0, zk)[zk] as f64;
        let want_self = w - 6.0 * exact;
        assert!((self_term - want_self).abs() <= 1e-2 * 6.0 * exact + 1e-6 * w, "Kt L = {ktl}: self {self_term:e} vs {want_self:e}");
    }
}

#[test]
fn deterministic_and_shards_equal_the_whole() {
    let mut b = Builder::new(1);
    b.closed_box(1.0, 2);
    b.medium(ZoneGrid { origin: [0.0; 3], cell: [0.5; 3], dims: [2, 2, 2] }, &[0.7]);
    let e = &b.e;
    let s = Settings { rays_per_element: 256, ..rays() };
    let n = e.element_count();
    let whole = compute(e, &s, 0..n, &|_| {}).unwrap().0;
    let parts: Vec<RawRows> = [0..5, 5..17, 17..n].into_iter().rev().map(|r| compute(e, &s, r, &|_| {}).unwrap().0).collect();
    let merged = crate::merge(parts).unwrap();
    assert_eq!(merged, whole);
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| compute(e, &s, 0..n, &|_| {}).unwrap().0);
    assert_eq!(one_thread, whole);
    assert!(crate::merge(vec![compute(e, &s, 0..5, &|_| {}).unwrap().0]).is_err());
    let _ = Method::Hemicube;
}



// ---------------------------------------------------------------------------------------------
// The hemi-cube (deterministic, biased). Its error has two parts, measured apart here:
// - the centre-point (midpoint-rule) error: a row is the factor from the patch's centroid. The
//   reference for that part is the midpoint rule itself, sum_i A_i F(centroid_i -> square), with
//   the exact point-to-polygon factor (Lambert's formula, `hemicube::point_to_polygon`, checked
//   against the catalogue's point-to-rectangle factor). Against the exact F this is O(h^2):
//   measured +9.5e-3, +2.5e-3, +5.1e-4 relative at d = 1 for 4 x 4, 8 x 8, 16 x 16 patches
//   (res 128), i.e. about 0.15 h^2 (d = 0.5: 0.27 h^2; d = 2: 0.06 h^2; perpendicular: below
//   1e-3 at every k, the singular edge is integrated by the hemi-cube, not by the midpoint rule).
// - aliasing: one ray per cell decides which patch takes the cell's delta factor. Per point and
//   target the error is about the delta factors of the cells the target's outline cuts, ~ 1/res
//   relative per pair with random sign; the block sum over 256 x 256 pairs keeps only the outer
//   outline, and the hemi-cube's rotation by the golden angle from patch to patch decorrelates
//   it over the 256 source points.
// ---------------------------------------------------------------------------------------------

fn hemicube(res: u32) -> Settings {
    Settings { method: Method::Hemicube, hemicube_resolution: res, ..Settings::default() }
}

/// `sum_i A_i F(centroid_i -> target polygon)` over patches `src` (normals +z): the midpoint rule
/// for the exchange area, which a perfect (alias-free) hemi-cube returns.
fn midpoint_rule(e: &Elements, src: std::ops::Range<usize>, target: &[DVec3]) -> f64 {
    src.map(|i| {
        assert_eq!(e.patch_normal[i], [0.0, 0.0, 1.0]);
        let c = DVec3::from(e.patch_centroid[i]);
        let poly: Vec<DVec3> = target.iter().map(|&p| p - c).collect();
        e.patch_area[i] * crate::hemicube::point_to_polygon(&poly)
    })
    .sum()
}

/// Parallel unit squares (16 x 16 patches each) at d = 1, 0.5, 2, at resolution 32 (3072 cells a
/// patch; 64 is no better here, the centre-point error dominates at 16 x 16 patches).
/// Aliasing (hemi-cube vs the midpoint rule): measured at most 1.4e-3 relative; bound 3e-3 =
/// 0.1 / res, i.e. a tenth of the per-pair outline error 1 / res, the outer outline's share left
/// after the block sum. Against the exact factor: the midpoint rule's own error (computed, not
/// assumed: `mid / exact - 1`) plus that aliasing bound.
#[test]
fn hemicube_parallel_squares_within_aliasing_and_centre_point_error() {
    let res = 32;
    for (d, exact) in [(1.0, 0.199825), (0.5, 0.415253), (2.0, 0.068590)] {
        let (e, lo, hi) = parallel_squares(d, 16, 1);
        let target = [DVec3::new(0.0, 0.0, d), DVec3::new(1.0, 0.0, d), DVec3::new(1.0, 1.0, d), DVec3::new(0.0, 1.0, d)];
        let mid = midpoint_rule(&e, lo.clone(), &target);
        let f = run(&e, &hemicube(res));
        let got = block(&f, 0, lo, hi);
        let alias = got / mid - 1.0;
        let centre = mid / exact - 1.0;
        println!("d = {d}: hemicube {got:.6} midpoint {mid:.6} exact {exact}: aliasing {alias:+.2e}, centre point {centre:+.2e}");
        assert!(alias.abs() < 0.1 / res as f64, "d = {d}: aliasing {alias:.2e}");
        assert!(centre > 0.0 && centre < 0.3 / 256.0, "d = {d}: midpoint rule {centre:.2e} (expected ~ 0.06..0.27 h^2, h = 1/16)");
        assert!((got / exact - 1.0).abs() < centre + 0.1 / res as f64, "d = {d}: F = {got}, exact {exact}");
    }
}

/// Perpendicular unit squares sharing an edge (16 x 16 patches each), res 32: exact 0.200044.
/// Near the common edge the midpoint rule over the floor's patches is not the hemi-cube's error
/// (the hemi-cube integrates the singular neighbourhood over each patch's hemisphere exactly but
/// for aliasing); measured error 1.0e-3 (res 32), 1.8e-4 (64), 2.3e-4 (128). Bound 3e-3 = 0.1 / res,
/// as for the parallel squares.
#[test]
fn hemicube_perpendicular_squares() {
    let res = 32;
    let mut b = Builder::new(1);
    let floor = b.quads(DVec3::ZERO, DVec3::X, DVec3::Y, 16, 16);
    let wall = b.quads(DVec3::ZERO, DVec3::Y, DVec3::Z, 16, 16);
    let target = [DVec3::ZERO, DVec3::Y, DVec3::new(0.0, 1.0, 1.0), DVec3::Z];
    let mid = midpoint_rule(&b.e, floor.clone(), &target);
    let f = run(&b.e, &hemicube(res));
    let got = block(&f, 0, floor, wall);
    let exact = 0.200044;
    println!("perpendicular: hemicube {got:.6} midpoint {mid:.6} exact {exact}");
    assert!((analytic::perpendicular_rectangles(1.0, 1.0, 1.0) - exact).abs() < 5e-7);
    assert!((got / exact - 1.0).abs() < 0.1 / res as f64, "F = {got}, exact {exact}");
    assert!((got / mid - 1.0).abs() < 0.1 / res as f64 + (mid / exact - 1.0).abs(), "F = {got}, midpoint {mid}");
}

/// A closed empty box: every hemi-cube cell sees a wall's front, so every row sums to its area
/// (to f32 storage rounding, 1e-6) and nothing escapes.
#[test]
fn hemicube_closed_empty_box_rows_sum_to_the_weight() {
    let mut b = Builder::new(1);
    b.closed_box(1.0, 4);
    let s = hemicube(16);
    let (raw, _) = compute(&b.e, &s, 0..b.e.element_count(), &|_| {}).unwrap();
    let f = run(&b.e, &s);
    for g in [&raw, &f] {
        for i in 0..g.n() {
            let sum: f64 = g.row(0, i).iter().map(|&x| x as f64).sum();
            assert_eq!(g.escape[i], 0.0, "row {i} leaks");
            assert!((sum / g.weight[i] - 1.0).abs() < 1e-6, "row {i}: {}", sum / g.weight[i]);
        }
        assert!(g.row_sum_defects().0 < 1e-6);
    }
}

/// One cubic zone in a closed black box (6 x 6 patches a face), Kt L from 1e-6 to 1e4: the
/// zone's row sums to 4 Kt V to 1e-6 (the self term is the remainder, summed in f64, stored in
/// f32), raw and smoothed; every row conserves. The zone-to-face factor after smoothing against
/// the independent integral: the smoothing takes it mostly from the face patches' rows (their
/// weight, 1/36 m^2 each, is far below 4 Kt V once Kt L > 0.01), whose cells deposit
/// `tau_in - tau_out` exactly along each cell ray; what is left is the centre-point error of the
/// face patches against the variation of the absorbed fraction across a patch, worst where the
/// skin depth 1/Kt is below a patch near the cube's edges. Measured worst face (3 / 6 / 9 patches
/// a side): Kt L = 0.1: 1.1e-2 / 7.2e-3 / 5.0e-3; 1: 3.7e-2 / 1.3e-2 / 6.9e-3; 10: 6.0e-2 /
/// 3.1e-2 / 1.9e-2 (about proportional to the patch size); 1e4: 8.5e-5. Bound 5e-2 at 6 x 6.
/// The raw zone row's own face factor is the seed's centre-point value, good in the thin limit
/// (6.663e-4 vs 6.664e-4 at Kt L = 1e-3) but 0.363 vs 0.446 at Kt L = 1 and 0 at 1e4 (nothing
/// leaves the centre; a skin of the zone does): it is printed, not asserted.
#[test]
fn hemicube_cubic_zone_in_black_box() {
    const KFACE: usize = 6;
    for ktl in [1e-6, 1e-3, 0.1, 1.0, 10.0, 1e4] {
        let mut b = Builder::new(1);
        let faces = b.closed_box(1.0, KFACE);
        b.medium(ZoneGrid { origin: [0.0; 3], cell: [1.0; 3], dims: [1, 1, 1] }, &[ktl]);
        let s = hemicube(16);
        let (raw, _) = compute(&b.e, &s, 0..b.e.element_count(), &|_| {}).unwrap();
        let f = run(&b.e, &s);
        let zk = b.e.patch_count();
        let w = 4.0 * ktl;
        for g in [&raw, &f] {
            assert_eq!(g.weight[zk], w);
            assert_eq!(g.escape[zk], 0.0);
            let row: f64 = g.row(0, zk).iter().map(|&x| x as f64).sum();
            assert!((row / w - 1.0).abs() < 1e-6, "Kt L = {ktl}: zone row / 4KtV = {}", row / w);
            assert!(g.row_sum_defects().0 < 1e-6);
        }
        let exact = cube_zone_to_face(1.0, ktl);
        let mut worst = 0.0f64;
        for (fi, face) in faces.iter().enumerate() {
            let got = block(&f, 0, zk..zk + 1, face.clone());
            let rel = (got / exact - 1.0).abs();
            worst = worst.max(rel);
            assert!(rel < 5e-2, "Kt L = {ktl}, face {fi}: VkSj = {got:e}, integral {exact:e}, relative {rel:.2e}");
        }
        println!("Kt L = {ktl}: worst face {worst:.2e}; raw zone row face {:.3e} vs {exact:.3e}", block(&raw, 0, zk..zk + 1, faces[0].clone()));
    }
}
