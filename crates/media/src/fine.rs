//! The scene's media at their own resolution ("fine medium"), for ray marching.
//!
//! [`build`](crate::build) resamples every medium onto one zone grid, which is what the zonal
//! method needs; a renderer or the Monte Carlo reference that marches rays can instead see the
//! media exactly as the scene gives them. A [`FineMedium`] is a list of *pieces*:
//!
//! - a **homogeneous box** (one scene `homogeneous` medium): constant coefficients, crossed with
//!   the analytic ray/box slab test (one segment, exact chord);
//! - a **voxel grid** (one scene `vdb` medium): a dense axis-aligned grid in world space at the
//!   VDB's own voxel size after placement, spanning the bounding box of the voxels kept, crossed
//!   with the 3D-DDA of [`ZoneGrid::walk`]. Each cell holds a `u32` row index (or vacuum) into a
//!   table of coefficient rows, one row per kept VDB voxel (a tile whose albedo and emission are
//!   constant is one row shared by all its cells); a row is `Kt | albedo | E`, `3 * bands` f64.
//!   Memory: 4 bytes per cell of the bounding box plus `24 * bands` bytes per kept voxel.
//!
//! The mapping rules are [`build`](crate::build)'s, through the same code: Kt, albedo and
//! emission grids and scales, the axis placements of [`placement`](crate::placement),
//! `vacuum_below` on the raw Kt grid value, albedo at most 1. `discretisation.vacuum_kt` applies
//! per voxel (and per homogeneous box): a voxel whose Kt is 0 or below it in every band is vacuum.
//! Rows are normalised as `build` normalises zones: albedo clamped to `[0, 1]`, emission 0 where
//! `Ka = Kt (1 - albedo)` is 0 (it would emit nothing).
//!
//! Where pieces overlap (two media), the coefficients combine as [`build`](crate::build) combines
//! overlapping media: Kt adds, the albedo is the Ks-weighted mean `sum Ks / sum Kt`, the emission
//! the Ka-weighted mean `sum Ka E / sum Ka`, so that the emitted power `4 Ka E` per unit volume
//! adds.
//!
//! [`FineMedium::walk`] is the one primitive: the intervals of constant coefficients along a ray,
//! in increasing `t`, vacuum skipped. It does not allocate: one piece crossed is a direct
//! pass-through (the box's one segment, or the DDA's cells); pieces crossed one after another are
//! passed through in turn; only where the rays' intervals in two or more pieces overlap are their
//! segments gathered (into a reused per-thread scratch) and merged at every boundary. Adjacent
//! intervals may carry equal coefficients (one interval per voxel crossed; equal neighbours are not
//! joined).

use crate::placement::AxisPlacement;
use crate::vdb::VdbFile;
use crate::{homogeneous_coefficients, MediaError, MediumStats, VdbSource};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::PathBuf;
use zonal_core::geom::ray_box;
use zonal_core::{DVec3, Ray, ZoneGrid};
use zonal_scene::{LoadedScene, Medium, VdbMedium};

/// The most cells one voxel grid may have (its `u32` index needs 4 bytes per cell: 256 MiB).
pub const MAX_FINE_CELLS: usize = 1 << 26;

/// A homogeneous box for [`FineMedium::from_boxes`]: `(min, max, kt[nb], albedo[nb], emission[nb])`.
pub type BoxSpec = ([f64; 3], [f64; 3], Vec<f64>, Vec<f64>, Vec<f64>);

/// A cell of a voxel grid that holds no medium.
const VAC: u32 = u32::MAX;

/// The scene's media as they are, for ray marching (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct FineMedium {
    nb: usize,
    pieces: Vec<Piece>,
    bounds: Option<(DVec3, DVec3)>,
}

/// One interval of constant coefficients along a ray; slices have one value per band.
#[derive(Clone, Copy, Debug)]
pub struct MediumSegment<'a> {
    /// Ray parameter where the interval starts.
    pub t0: f64,
    /// Ray parameter where it ends (`t1 > t0`).
    pub t1: f64,
    /// Extinction coefficient per band (1/m).
    pub kt: &'a [f64],
    /// Single-scattering albedo per band.
    pub albedo: &'a [f64],
    /// Emission `E` per band (W/m^2: the medium emits `Ka E / pi` radiance per unit length).
    pub emission: &'a [f64],
}

#[derive(Clone, Debug)]
enum Shape {
    /// The piece's bounds are the box; `rows` holds its one row.
    Box,
    /// A voxel grid: per cell the row index, or [`VAC`].
    Grid { grid: ZoneGrid, index: Vec<u32> },
}

#[derive(Clone, Debug)]
struct Piece {
    lo: DVec3,
    hi: DVec3,
    shape: Shape,
    /// Rows of `3 * nb` values: Kt, albedo, emission.
    rows: Vec<f64>,
}

impl Piece {
    #[inline]
    fn row(&self, r: u32, nb: usize) -> (&[f64], &[f64], &[f64]) {
        let s = &self.rows[r as usize * 3 * nb..(r as usize + 1) * 3 * nb];
        (&s[..nb], &s[nb..2 * nb], &s[2 * nb..])
    }

    /// Passes this piece's segments on `[t0, t1]` straight to `visit`; false when `visit` stopped.
    #[inline]
    fn walk(&self, nb: usize, ray: &Ray, t0: f64, t1: f64, visit: &mut impl FnMut(&MediumSegment) -> bool) -> bool {
        match &self.shape {
            Shape::Box => {
                let Some((a, b)) = ray_box(ray, self.lo, self.hi, t0, t1) else { return true };
                if b <= a {
                    return true;
                }
                let (kt, albedo, emission) = self.row(0, nb);
                visit(&MediumSegment { t0: a, t1: b, kt, albedo, emission })
            }
            Shape::Grid { grid, index } => {
                let mut go = true;
                grid.walk(ray, t0, t1, |s| {
                    let r = index[s.cell as usize];
                    if r == VAC {
                        return true;
                    }
                    let (kt, albedo, emission) = self.row(r, nb);
                    go = visit(&MediumSegment { t0: s.t0, t1: s.t1, kt, albedo, emission });
                    go
                });
                go
            }
        }
    }

    /// Appends this piece's non-vacuum segments on `[t0, t1]` as `(t0, t1, row)`.
    fn collect(&self, ray: &Ray, t0: f64, t1: f64, out: &mut Vec<(f64, f64, u32)>) {
        match &self.shape {
            Shape::Box => {
                if let Some((a, b)) = ray_box(ray, self.lo, self.hi, t0, t1) {
                    if b > a {
                        out.push((a, b, 0));
                    }
                }
            }
            Shape::Grid { grid, index } => grid.walk(ray, t0, t1, |s| {
                let r = index[s.cell as usize];
                if r != VAC {
                    out.push((s.t0, s.t1, r));
                }
                true
            }),
        }
    }

    /// The row at `p`, if `p` is inside a non-vacuum part (boxes are half-open, `[lo, hi)`).
    fn row_at(&self, p: DVec3) -> Option<u32> {
        match &self.shape {
            Shape::Box => (p.cmpge(self.lo).all() && p.cmplt(self.hi).all()).then_some(0),
            Shape::Grid { grid, index } => grid.cell_of(p).map(|c| index[c as usize]).filter(|&r| r != VAC),
        }
    }
}

/// Reused buffers for merging overlapping pieces.
#[derive(Default)]
struct Scratch {
    /// Pieces the ray crosses: (entry t, exit t, piece).
    hits: Vec<(f64, f64, u32)>,
    /// Per piece of a cluster: its segments, and the cursor into them.
    segs: Vec<Vec<(f64, f64, u32)>>,
    cursor: Vec<usize>,
    /// Kt, Ks, Ka, Ka E accumulators and the merged Kt | albedo | E (`7 * nb`).
    merged: Vec<f64>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Runs `f` with this thread's scratch, or a fresh one when it is in use (a `visit` that walks
/// again).
fn with_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    let mut f = Some(f);
    let r = SCRATCH.try_with(|s| match s.try_borrow_mut() {
        Ok(mut s) => Some((f.take().expect("called once"))(&mut s)),
        Err(_) => None,
    });
    match r {
        Ok(Some(r)) => r,
        _ => (f.take().expect("called once"))(&mut Scratch::default()),
    }
}

/// Normalises one row in place: albedo clamped to [0, 1], emission 0 where Ka is 0.
fn normalise(row: &mut [f64], nb: usize) {
    for b in 0..nb {
        let om = row[nb + b].clamp(0.0, 1.0);
        row[nb + b] = if om.is_nan() { 0.0 } else { om };
        let ka = row[b] * (1.0 - row[nb + b]);
        if ka.is_nan() || ka <= 0.0 {
            row[2 * nb + b] = 0.0;
        }
    }
}

/// Adds a row into the accumulators `acc` (`4 * nb`: Kt, Ks, Ka, Ka E).
#[inline]
fn accumulate(acc: &mut [f64], kt: &[f64], albedo: &[f64], emission: &[f64]) {
    let nb = kt.len();
    for b in 0..nb {
        let ks = albedo[b] * kt[b];
        let ka = (kt[b] - ks).max(0.0);
        acc[b] += kt[b];
        acc[nb + b] += ks;
        acc[2 * nb + b] += ka;
        acc[3 * nb + b] += ka * emission[b];
    }
}

/// The merged coefficients of accumulators `acc` into `kt`, `albedo`, `emission`.
#[inline]
fn resolve(acc: &[f64], kt: &mut [f64], albedo: &mut [f64], emission: &mut [f64]) {
    let nb = kt.len();
    for b in 0..nb {
        let (t, ks, ka, kae) = (acc[b], acc[nb + b], acc[2 * nb + b], acc[3 * nb + b]);
        kt[b] = t;
        albedo[b] = if t > 0.0 { (ks / t).clamp(0.0, 1.0) } else { 0.0 };
        emission[b] = if ka > 0.0 { kae / ka } else { 0.0 };
    }
}

impl FineMedium {
    /// Reads every medium of the scene (each VDB file once) with the same mapping rules as
    /// [`build`](crate::build) (Kt, albedo and emission grids and scales, placement,
    /// `vacuum_below`); the scene's `discretisation.vacuum_kt` applies per voxel too.
    pub fn from_scene(scene: &LoadedScene) -> Result<FineMedium, MediaError> {
        let nb = scene.band_count();
        let vacuum_kt = scene.scene.discretisation.vacuum_kt;
        let vacuum = |kt: &[f64]| kt.iter().all(|&x| x <= 0.0 || x < vacuum_kt);
        let mut m = FineMedium::empty(nb);
        let mut files: HashMap<PathBuf, VdbFile> = HashMap::new();
        for (i, med) in scene.scene.media.iter().enumerate() {
            match med {
                Medium::Homogeneous(h) => {
                    let (kt, albedo, emission) = homogeneous_coefficients(scene, i, h, nb)?;
                    if !vacuum(&kt) {
                        m.push_box(h.min, h.max, &kt, &albedo, &emission);
                    }
                }
                Medium::Vdb(v @ VdbMedium { file, placement, .. }) => {
                    let path = scene.resolve(file);
                    let at =
                        AxisPlacement::new(placement).map_err(|message| MediaError::Scene(zonal_scene::SceneError::new(&scene.path, format!("media[{i}].placement"), message)))?;
                    let f = match files.entry(path.clone()) {
                        std::collections::hash_map::Entry::Occupied(o) => o.into_mut(),
                        std::collections::hash_map::Entry::Vacant(v) => v.insert(VdbFile::open(&path)?),
                    };
                    let mut ms = MediumStats::default();
                    let vs = VdbSource::open(f, v, nb, &mut ms)?;
                    if let Some(piece) = voxel_piece(&vs, &at, nb, vacuum_kt, &path)? {
                        m.push_piece(piece);
                    }
                }
            }
        }
        Ok(m)
    }

    /// No media, `bands` bands.
    pub fn empty(bands: usize) -> FineMedium {
        FineMedium { nb: bands, pieces: vec![], bounds: None }
    }

    /// True when there is no medium at all.
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// Number of bands.
    pub fn bands(&self) -> usize {
        self.nb
    }

    /// World bounds of all media (`None` when empty).
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        self.bounds
    }

    /// Non-vacuum voxels of all voxel grids (a homogeneous box counts none).
    pub fn voxel_count(&self) -> u64 {
        self.pieces
            .iter()
            .map(|p| match &p.shape {
                Shape::Box => 0,
                Shape::Grid { index, .. } => index.iter().filter(|&&r| r != VAC).count() as u64,
            })
            .sum()
    }

    /// The zone grid of `e` as a fine medium: one voxel per zone with the zone's Kt, albedo and
    /// emission, vacuum cells empty. Tracing it is tracing the zones (tests, and element sets
    /// built without a scene).
    pub fn from_zones(e: &zonal_core::Elements) -> FineMedium {
        let nb = e.band_count();
        let Some(grid) = e.grid else { return FineMedium::empty(nb) };
        let cells = grid.cell_count();
        let (mut kt, mut al, mut em) = (vec![0.0; cells * nb], vec![0.0; cells * nb], vec![0.0; cells * nb]);
        for (c, &k) in e.cell_zone.iter().enumerate() {
            if k != zonal_core::VACUUM {
                let k = k as usize;
                kt[c * nb..(c + 1) * nb].copy_from_slice(&e.zone_kt[k * nb..(k + 1) * nb]);
                al[c * nb..(c + 1) * nb].copy_from_slice(&e.zone_albedo[k * nb..(k + 1) * nb]);
                em[c * nb..(c + 1) * nb].copy_from_slice(&e.zone_emission[k * nb..(k + 1) * nb]);
            }
        }
        FineMedium::from_voxels(nb, grid, kt, al, em)
    }

    /// Cells of all voxel grids, vacuum included (what the dense index costs: 4 bytes each).
    pub fn cell_count(&self) -> u64 {
        self.pieces.iter().map(|p| if let Shape::Grid { index, .. } = &p.shape { index.len() as u64 } else { 0 }).sum()
    }

    /// The voxel grids' geometry, in piece order.
    pub fn grids(&self) -> Vec<ZoneGrid> {
        self.pieces.iter().filter_map(|p| if let Shape::Grid { grid, .. } = &p.shape { Some(*grid) } else { None }).collect()
    }

    /// Per band, the integral of Kt dV over all pieces (m^2); overlaps count once per piece, as Kt
    /// adds there.
    pub fn kt_integral(&self) -> Vec<f64> {
        let nb = self.nb;
        let mut out = vec![0.0; nb];
        for p in &self.pieces {
            match &p.shape {
                Shape::Box => {
                    let e = p.hi - p.lo;
                    for (b, o) in out.iter_mut().enumerate() {
                        *o += p.rows[b] * e.x * e.y * e.z;
                    }
                }
                Shape::Grid { grid, index } => {
                    // Cells per row, then rows times their volume.
                    let mut n = vec![0u64; p.rows.len() / (3 * nb).max(1)];
                    for &r in index.iter().filter(|&&r| r != VAC) {
                        n[r as usize] += 1;
                    }
                    let v = grid.cell_volume();
                    for (r, &c) in n.iter().enumerate() {
                        for (b, o) in out.iter_mut().enumerate() {
                            *o += p.rows[r * 3 * nb + b] * c as f64 * v;
                        }
                    }
                }
            }
        }
        out
    }

    /// True when bands `a` and `b` have bitwise the same Kt everywhere (they can share free-flight
    /// sampling).
    pub fn same_kt(&self, a: usize, b: usize) -> bool {
        let nb = self.nb;
        self.pieces.iter().all(|p| p.rows.chunks_exact(3 * nb).all(|r| r[a].to_bits() == r[b].to_bits()))
    }

    /// Calls `visit` for each interval of constant coefficients on `[t0, t1]` along `ray` (unit
    /// direction), in increasing `t`, skipping vacuum; stops when `visit` returns false. Where
    /// pieces overlap, Kt adds, the albedo is the Ks-weighted mean and the emission the
    /// Ka-weighted mean (the rules `build` uses when media overlap).
    #[inline]
    pub fn walk(&self, ray: &Ray, t0: f64, t1: f64, mut visit: impl FnMut(&MediumSegment) -> bool) {
        if t1.is_nan() || t0.is_nan() || t1 <= t0 {
            return;
        }
        match self.pieces.len() {
            0 => {}
            1 => {
                self.pieces[0].walk(self.nb, ray, t0, t1, &mut visit);
            }
            _ => with_scratch(|s| self.walk_several(s, ray, t0, t1, &mut visit)),
        }
    }

    /// [`walk`](Self::walk) over several pieces: each run of pieces whose intervals along the
    /// ray overlap is merged; a piece crossed alone is passed through.
    fn walk_several(&self, s: &mut Scratch, ray: &Ray, t0: f64, t1: f64, visit: &mut impl FnMut(&MediumSegment) -> bool) {
        let nb = self.nb;
        s.hits.clear();
        for (i, p) in self.pieces.iter().enumerate() {
            if let Some((a, b)) = ray_box(ray, p.lo, p.hi, t0, t1) {
                if b > a {
                    s.hits.push((a, b, i as u32));
                }
            }
        }
        s.hits.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        let mut h = 0;
        while h < s.hits.len() {
            // The cluster [h, e): pieces whose intervals overlap the running union.
            let (ca, mut cb) = (s.hits[h].0, s.hits[h].1);
            let mut e = h + 1;
            while e < s.hits.len() && s.hits[e].0 < cb {
                cb = cb.max(s.hits[e].1);
                e += 1;
            }
            if e == h + 1 {
                let (a, b, i) = s.hits[h];
                if !self.pieces[i as usize].walk(nb, ray, a, b, visit) {
                    return;
                }
            } else {
                let n = e - h;
                if s.segs.len() < n {
                    s.segs.resize_with(n, Vec::new);
                }
                s.cursor.clear();
                s.cursor.resize(n, 0);
                for (j, hit) in s.hits[h..e].iter().enumerate() {
                    s.segs[j].clear();
                    self.pieces[hit.2 as usize].collect(ray, ca, cb, &mut s.segs[j]);
                }
                s.merged.resize(7 * nb, 0.0);
                let ids: SmallPieces = s.hits[h..e].iter().map(|x| x.2).collect();
                if !self.merge(s, &ids, ca, cb, visit) {
                    return;
                }
            }
            h = e;
        }
    }

    /// Sweeps the gathered segments of the pieces `ids` (in `s.segs`) over `[a, b]`, visiting
    /// every elementary interval covered by at least one of them.
    fn merge(&self, s: &mut Scratch, ids: &SmallPieces, a: f64, b: f64, visit: &mut impl FnMut(&MediumSegment) -> bool) -> bool {
        let nb = self.nb;
        let n = ids.len();
        let mut t = a;
        loop {
            // Next boundary after t, and whether any piece is active on [t, next).
            let mut next = b;
            let mut active = 0usize;
            let mut last = usize::MAX;
            for j in 0..n {
                let segs = &s.segs[j];
                let mut c = s.cursor[j];
                while c < segs.len() && segs[c].1 <= t {
                    c += 1;
                }
                s.cursor[j] = c;
                if c < segs.len() {
                    let (s0, s1, _) = segs[c];
                    if s0 <= t {
                        active += 1;
                        last = j;
                        next = next.min(s1);
                    } else {
                        next = next.min(s0);
                    }
                }
            }
            if next <= t {
                return true;
            }
            if active == 1 {
                let (_, _, r) = s.segs[last][s.cursor[last]];
                let (kt, albedo, emission) = self.pieces[ids.get(last) as usize].row(r, nb);
                if !visit(&MediumSegment { t0: t, t1: next, kt, albedo, emission }) {
                    return false;
                }
            } else if active > 1 {
                let (acc, out) = s.merged.split_at_mut(4 * nb);
                acc.fill(0.0);
                for j in 0..n {
                    let c = s.cursor[j];
                    if let Some(&(s0, _, r)) = s.segs[j].get(c) {
                        if s0 <= t {
                            let (kt, albedo, emission) = self.pieces[ids.get(j) as usize].row(r, nb);
                            accumulate(acc, kt, albedo, emission);
                        }
                    }
                }
                let (kt, rest) = out.split_at_mut(nb);
                let (albedo, emission) = rest.split_at_mut(nb);
                resolve(acc, kt, albedo, emission);
                if !visit(&MediumSegment { t0: t, t1: next, kt, albedo, emission }) {
                    return false;
                }
            }
            if next >= b {
                return true;
            }
            t = next;
        }
    }

    /// Optical depth `int Kt ds` per band on `[t0, t1]` into `out` (length `bands`).
    pub fn optical_depth(&self, ray: &Ray, t0: f64, t1: f64, out: &mut [f64]) {
        out.fill(0.0);
        self.walk(ray, t0, t1, |s| {
            let d = s.t1 - s.t0;
            for (o, &k) in out.iter_mut().zip(s.kt) {
                *o += k * d;
            }
            true
        });
    }

    /// Coefficients at the point `p` (Kt, albedo, emission per band) into the three slices;
    /// zeros in vacuum. Boxes and cells are half-open (`[lo, hi)`).
    pub fn at(&self, p: DVec3, kt: &mut [f64], albedo: &mut [f64], emission: &mut [f64]) {
        let nb = self.nb;
        kt.fill(0.0);
        albedo.fill(0.0);
        emission.fill(0.0);
        let mut found: Option<(usize, u32)> = None;
        let mut several = false;
        for (i, piece) in self.pieces.iter().enumerate() {
            if !(p.cmpge(piece.lo).all() && p.cmple(piece.hi).all()) {
                continue;
            }
            if let Some(r) = piece.row_at(p) {
                if found.is_some() {
                    several = true;
                    break;
                }
                found = Some((i, r));
            }
        }
        if !several {
            if let Some((i, r)) = found {
                let (k, a, e) = self.pieces[i].row(r, nb);
                kt.copy_from_slice(k);
                albedo.copy_from_slice(a);
                emission.copy_from_slice(e);
            }
            return;
        }
        let mut acc = vec![0.0; 4 * nb];
        for piece in &self.pieces {
            if let Some(r) = piece.row_at(p) {
                let (k, a, e) = piece.row(r, nb);
                accumulate(&mut acc, k, a, e);
            }
        }
        resolve(&acc, kt, albedo, emission);
    }

    /// A medium from explicit homogeneous boxes `(min, max, kt[nb], albedo[nb], emission[nb])`;
    /// boxes with no volume or Kt 0 in every band are left out.
    pub fn from_boxes(bands: usize, boxes: Vec<BoxSpec>) -> FineMedium {
        let mut m = FineMedium::empty(bands);
        for (lo, hi, kt, albedo, emission) in boxes {
            assert!(kt.len() == bands && albedo.len() == bands && emission.len() == bands, "from_boxes: {bands} values per band expected");
            if kt.iter().any(|&k| k > 0.0) && (0..3).all(|a| hi[a] > lo[a]) {
                m.push_box(lo, hi, &kt, &albedo, &emission);
            }
        }
        m
    }

    /// A medium of one voxel grid: `grid`'s geometry, per-cell Kt, albedo and emission
    /// (cell-major, band-fastest; cell order x fastest as [`ZoneGrid::linear`]). Cells with Kt 0
    /// in every band are vacuum.
    pub fn from_voxels(bands: usize, grid: ZoneGrid, kt: Vec<f64>, albedo: Vec<f64>, emission: Vec<f64>) -> FineMedium {
        let cells = grid.cell_count();
        assert!(kt.len() == cells * bands && albedo.len() == cells * bands && emission.len() == cells * bands, "from_voxels: {cells} cells x {bands} bands expected");
        let mut index = vec![VAC; cells];
        let mut rows = vec![];
        for (c, ix) in index.iter_mut().enumerate() {
            let k = &kt[c * bands..(c + 1) * bands];
            if !k.iter().any(|&x| x > 0.0) {
                continue;
            }
            *ix = (rows.len() / (3 * bands)) as u32;
            let start = rows.len();
            rows.extend_from_slice(k);
            rows.extend_from_slice(&albedo[c * bands..(c + 1) * bands]);
            rows.extend_from_slice(&emission[c * bands..(c + 1) * bands]);
            normalise(&mut rows[start..], bands);
        }
        let mut m = FineMedium::empty(bands);
        if !rows.is_empty() {
            m.push_piece(Piece { lo: grid.min(), hi: grid.max(), shape: Shape::Grid { grid, index }, rows });
        }
        m
    }

    fn push_box(&mut self, lo: [f64; 3], hi: [f64; 3], kt: &[f64], albedo: &[f64], emission: &[f64]) {
        let mut rows = [kt, albedo, emission].concat();
        normalise(&mut rows, self.nb);
        self.push_piece(Piece { lo: DVec3::from(lo), hi: DVec3::from(hi), shape: Shape::Box, rows });
    }

    fn push_piece(&mut self, p: Piece) {
        self.bounds = Some(match self.bounds {
            None => (p.lo, p.hi),
            Some((a, b)) => (a.min(p.lo), b.max(p.hi)),
        });
        self.pieces.push(p);
    }
}

/// The piece ids of one merged cluster (usually two or three).
struct SmallPieces {
    inline: [u32; 8],
    heap: Vec<u32>,
    len: usize,
}

impl SmallPieces {
    fn len(&self) -> usize {
        self.len
    }
    #[inline]
    fn get(&self, j: usize) -> u32 {
        if self.len <= 8 {
            self.inline[j]
        } else {
            self.heap[j]
        }
    }
}

impl FromIterator<u32> for SmallPieces {
    fn from_iter<I: IntoIterator<Item = u32>>(it: I) -> Self {
        let mut s = SmallPieces { inline: [0; 8], heap: vec![], len: 0 };
        for x in it {
            if s.len < 8 {
                s.inline[s.len] = x;
            } else {
                if s.heap.is_empty() {
                    s.heap.extend_from_slice(&s.inline);
                }
                s.heap.push(x);
            }
            s.len += 1;
        }
        s
    }
}

/// The placed world grid of one VDB medium over the index-space cells `lo..=hi` (inclusive) in
/// units of `1 / per` voxel: cell `q` spans `q / per - 1/2 .. (q + 1) / per - 1/2` in index space
/// (`per` 1: the voxels; 2: half voxels). Refuses more than [`MAX_FINE_CELLS`] cells.
struct PlacedCells<'a> {
    grid: ZoneGrid,
    lo: [i64; 3],
    dl: [i64; 3],
    at: &'a AxisPlacement,
}

impl<'a> PlacedCells<'a> {
    fn new(vs: &VdbSource, at: &'a AxisPlacement, lo: [i64; 3], hi: [i64; 3], per: i64, path: &std::path::Path) -> Result<Self, MediaError> {
        let dl: [i64; 3] = std::array::from_fn(|a| hi[a] - lo[a] + 1);
        if dl.iter().map(|&d| d as f64).product::<f64>() > MAX_FINE_CELLS as f64 {
            let what = if per == 1 { "voxels" } else { "half-voxel cells (interpolation trilinear; \"box\" holds 8 times fewer)" };
            return Err(MediaError::Grid {
                file: path.to_path_buf(),
                grid: vs.ktg.name.clone(),
                message: format!("the kept {what} span {dl:?}, more than the {MAX_FINE_CELLS} cells a fine medium holds: raise vacuum_below or crop the cache"),
            });
        }
        let map = vs.ktg.map;
        let (scale, trans) = (DVec3::from(map.scale), DVec3::from(map.translation));
        let local = |q: [i64; 3]| DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64) / per as f64 - 0.5;
        let (wlo, _) = at.map_box(local(lo) * scale + trans, local(hi.map(|x| x + 1)) * scale + trans);
        let mut dims = [0u32; 3];
        let mut cell = [0.0; 3];
        for a in 0..3 {
            dims[at.perm[a]] = dl[a] as u32;
            cell[at.perm[a]] = map.scale[a] * at.scale / per as f64;
        }
        Ok(PlacedCells { grid: ZoneGrid { origin: wlo.to_array(), cell, dims }, lo, dl, at })
    }

    /// The world grid's linear index of cell `q`: axis a goes to world axis perm[a], reversed
    /// where negated.
    fn linear(&self, q: [i64; 3]) -> usize {
        let mut w = [0u32; 3];
        for a in 0..3 {
            let l = q[a] - self.lo[a];
            w[self.at.perm[a]] = if self.at.sign[a] > 0.0 { l } else { self.dl[a] - 1 - l } as u32;
        }
        self.grid.linear(w[0], w[1], w[2]) as usize
    }
}

/// The voxel grid of one VDB medium: the dense world grid over the kept voxels' bounding box, at
/// the VDB's voxel size after placement. `None` when every voxel is vacuum.
fn voxel_piece(vs: &VdbSource, at: &AxisPlacement, nb: usize, vacuum_kt: f64, path: &std::path::Path) -> Result<Option<Piece>, MediaError> {
    if vs.interpolation == zonal_scene::Interpolation::Trilinear {
        return half_voxel_piece(vs, at, nb, vacuum_kt, path);
    }
    // Bounding box of the kept items in index space (inclusive voxel indices).
    let Some((ilo, ihi)) = vs.kept_index_box() else {
        return Ok(None);
    };
    let cells = PlacedCells::new(vs, at, ilo, ihi, 1, path)?;
    let mut index = vec![VAC; cells.grid.cell_count()];
    let mut rows: Vec<f64> = vec![];
    let mut row = vec![0.0; 3 * nb];
    let mut counts = crate::MediumStats::default();
    vs.visit(|ijk, size, raw| {
        for b in 0..nb {
            row[b] = vs.kscale[b] * raw;
            row[nb + b] = vs.alb.get(b, ijk);
        }
        vs.emission_into(ijk, raw, &mut row[2 * nb..])?;
        if row[..nb].iter().all(|&x| x <= 0.0 || x < vacuum_kt) {
            return Ok(());
        }
        normalise(&mut row, nb);
        let r = (rows.len() / (3 * nb)) as u32;
        rows.extend_from_slice(&row);
        let i0 = ijk.map(|x| x as i64);
        let s = size as i64;
        for dk in 0..s {
            for dj in 0..s {
                for di in 0..s {
                    index[cells.linear([i0[0] + di, i0[1] + dj, i0[2] + dk])] = r;
                }
            }
        }
        Ok(())
    }, &mut counts)?;
    if rows.is_empty() {
        return Ok(None);
    }
    let grid = cells.grid;
    Ok(Some(Piece { lo: grid.min(), hi: grid.max(), shape: Shape::Grid { grid, index }, rows }))
}

/// [`voxel_piece`] for `interpolation: trilinear`: the grid of half-voxel cells
/// ([`VdbSource::visit_trilinear`]) over their bounding box.
fn half_voxel_piece(vs: &VdbSource, at: &AxisPlacement, nb: usize, vacuum_kt: f64, path: &std::path::Path) -> Result<Option<Piece>, MediaError> {
    let mut kept: Vec<([i64; 3], u32)> = vec![];
    let mut rows: Vec<f64> = vec![];
    let mut counts = crate::MediumStats::default();
    vs.visit_trilinear(
        |q, row| {
            if row[..nb].iter().all(|&x| x <= 0.0 || x < vacuum_kt) {
                return Ok(());
            }
            kept.push((q, (rows.len() / (3 * nb)) as u32));
            let start = rows.len();
            rows.extend_from_slice(row);
            normalise(&mut rows[start..], nb);
            Ok(())
        },
        &mut counts,
    )?;
    if kept.is_empty() {
        return Ok(None);
    }
    let (mut qlo, mut qhi) = ([i64::MAX; 3], [i64::MIN; 3]);
    for (q, _) in &kept {
        for a in 0..3 {
            qlo[a] = qlo[a].min(q[a]);
            qhi[a] = qhi[a].max(q[a]);
        }
    }
    let cells = PlacedCells::new(vs, at, qlo, qhi, 2, path)?;
    let mut index = vec![VAC; cells.grid.cell_count()];
    for (q, r) in kept {
        index[cells.linear(q)] = r;
    }
    let grid = cells.grid;
    Ok(Some(Piece { lo: grid.min(), hi: grid.max(), shape: Shape::Grid { grid, index }, rows }))
}

#[cfg(test)]
#[path = "fine_tests.rs"]
mod tests;
