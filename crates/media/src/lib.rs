//! `zonal-media`: the scene's participating media into zones on one axis-aligned grid.
//!
//! Overview:
//! - [`build`] turns every medium of a [`LoadedScene`] into the zone half of an [`Elements`]: the
//!   [`ZoneGrid`], the non-vacuum zones (per-band Kt, albedo, emission; volume) and the cell-to-zone
//!   lookup; it returns [`MediaStats`] for the stage report.
//! - [`vdb`]: reading OpenVDB float grids with vdb-rs 0.6, with every vdb-rs call guarded.
//! - [`placement`]: the placements that keep voxels axis-aligned boxes.
//! - [`fine`]: the media at their own resolution ([`FineMedium`]: homogeneous boxes and one voxel
//!   grid per VDB medium, read by the same rules as [`build`]), for ray marching.
//!
//! The model (docs/model.md section 1, eqs. 5, 10, 14b): every medium is a set of *sources*, boxes of
//! constant `Ka`, `Ks` and emission `E`: a homogeneous medium is one box, a VDB medium one box per
//! active voxel (or tile) of its Kt grid. Sources are resampled onto the zone grid by exact volume
//! overlap, and overlapping media add:
//!
//! | zone quantity | rule |
//! |---|---|
//! | `Kt_k` | `(sum over sources of Kt_s |s ∩ k|) / V_k`: the integral of Kt dV is kept exactly |
//! | `Om_k` | `(sum Ks_s |s ∩ k|) / (sum Kt_s |s ∩ k|)`: the Ks-weighted albedo |
//! | `E_k` | `(sum Ka_s E_s |s ∩ k|) / (sum Ka_s |s ∩ k|)`: so the zone emits `4 Ka_k E_k V_k`, the sources' total |
//! | `V_k` | the cell's volume (a partly covered cell holds the volume-weighted coefficients) |
//! | vacuum | a cell whose Kt is below `discretisation.vacuum_kt` in every band is no zone (`cell_zone = VACUUM`) |
//!
//! The grid rule: the grid spans the bounding box of all sources (for a VDB, of the voxels kept
//! after `vacuum_below`), from its minimum corner, in cells of `discretisation.zone_size`: cubes
//! for one number, `dx x dy x dz` for `[dx, dy, dz]` (every rule below applies per axis);
//! the last cell along an axis may stick out past the media (`ceil`, with a relative slack of 1e-9
//! so that a whole number of cells up to rounding gets no sliver layer). When the scene's only
//! medium is one homogeneous box, the cell is instead shrunk per axis to `extent / ceil(extent /
//! zone_size)`, so that whole cells span the box exactly and every zone is fully inside it. When
//! the only medium is a VDB whose placed voxels are cubes of edge `h` and `zone_size` along an
//! axis is a whole number `m` of voxels up to 1e-6 relative, the cell along that axis is exactly
//! `m h`: the grid starts on a voxel boundary, so every zone holds whole voxels (Blender's voxel
//! size is a float32, 0.05000000074505806 for 0.05, and cubes of a plain 0.1 would cut slivers off
//! voxels).
#![deny(missing_docs)]

pub mod blackbody;
pub mod fine;
pub mod placement;
pub mod vdb;
pub mod vdb_check;

pub use fine::{FineMedium, MediumSegment};

use placement::AxisPlacement;
use std::path::PathBuf;
use vdb::{FloatGrid, Sampler, VdbFile};
use zonal_core::{DVec3, Elements, ZoneGrid, VACUUM};
use zonal_scene::{GridValue, HomogeneousMedium, LoadedScene, Medium, VdbMedium};

/// The most grid cells [`build`] makes (each needs `32 * bands` bytes while resampling).
pub const MAX_CELLS: usize = 1 << 24;

/// A medium could not be turned into zones. Every message names the file and grid, or the scene
/// field, and the fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MediaError {
    /// A VDB file is unreadable, not a VDB file, or corrupt.
    #[error("{}: {message}", file.display())]
    File {
        /// The VDB file.
        file: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A grid of a VDB file is missing, of the wrong type, unreadable, or has bad values.
    #[error("{}: grid {grid:?}: {message}", file.display())]
    Grid {
        /// The VDB file.
        file: PathBuf,
        /// The grid's name.
        grid: String,
        /// What went wrong.
        message: String,
    },
    /// A scene field asks for something this stage cannot do.
    #[error(transparent)]
    Scene(#[from] zonal_scene::SceneError),
}

/// What one medium contributed, for the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MediumStats {
    /// Name, or `media[i]`.
    pub name: String,
    /// `homogeneous` or `vdb`.
    pub kind: &'static str,
    /// The VDB file, if any.
    pub file: Option<PathBuf>,
    /// Active voxels read, per grid used (tiles counted as the voxels they cover).
    pub voxels_read: Vec<(String, u64)>,
    /// Voxels of the Kt grid kept (value at least `vacuum_below` and not 0).
    pub voxels_kept: u64,
    /// Voxels of the Kt grid left out as vacuum (below `vacuum_below`, or 0).
    pub voxels_vacuum: u64,
    /// The integral of Kt dV over the medium as given (after `vacuum_below`), per band, m^2.
    pub kt_integral: Vec<f64>,
    /// World bounding box of what was kept, `[min, max]`, or `None` when nothing was.
    pub bounds: Option<[[f64; 3]; 2]>,
    /// A VDB medium's placed voxel edge (m).
    pub voxel: Option<f64>,
    /// Voxels that emit (`radiance`, `blackbody`) with a Kt grid value below `vacuum_below`,
    /// kept at `vacuum_below` so that their light stays (Cycles draws emission whatever the
    /// density).
    pub emitting_voxels_raised: u64,
    /// Emitting voxels left out: outside the Kt grid's active voxels, or at Kt 0 with
    /// `vacuum_below` 0.
    pub emitting_voxels_left_out: u64,
    /// Blocks of 8^3 voxels in `cycles_bounds` (0 without it).
    pub cycles_bounds_blocks: u64,
}

/// What [`build`] did, for the report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MediaStats {
    /// The zone grid, `None` when there are no zones.
    pub grid: Option<ZoneGrid>,
    /// Zones made.
    pub zones: u64,
    /// Grid cells left out as vacuum.
    pub empty_zones_left_out: u64,
    /// Per band: the integral of Kt dV of all media as given, m^2.
    pub kt_integral_input: Vec<f64>,
    /// Per band: `sum_k Kt_k V_k` over the zones made, m^2.
    pub kt_integral_zones: Vec<f64>,
    /// Per band: the integral of Kt dV in the cells left out as vacuum, m^2 (input = zones + this).
    pub kt_integral_left_out: Vec<f64>,
    /// Per medium.
    pub media: Vec<MediumStats>,
    /// Why there are no zones, when there are none.
    pub no_zones_because: Option<String>,
}

/// Constant-coefficient boxes, the media as given (see the crate docs).
struct Sources {
    nb: usize,
    boxes: Vec<(DVec3, DVec3)>,
    /// Per source, `4 * nb` values: Kt, Ks, Ka, Ka E per band.
    coef: Vec<f64>,
}

impl Sources {
    /// Adds a box; `kt`, `albedo`, `e` per band. Returns the box's world volume.
    fn push(&mut self, lo: DVec3, hi: DVec3, kt: impl Fn(usize) -> f64, albedo: impl Fn(usize) -> f64, e: impl Fn(usize) -> f64, stats: &mut MediumStats) {
        let vol = (hi - lo).x * (hi - lo).y * (hi - lo).z;
        let nb = self.nb;
        let start = self.coef.len();
        self.coef.resize(start + 4 * nb, 0.0);
        for b in 0..nb {
            let (t, om) = (kt(b), albedo(b));
            let ks = om * t;
            let ka = (t - ks).max(0.0);
            self.coef[start + b] = t;
            self.coef[start + nb + b] = ks;
            self.coef[start + 2 * nb + b] = ka;
            self.coef[start + 3 * nb + b] = ka * e(b);
            stats.kt_integral[b] += t * vol;
        }
        self.boxes.push((lo, hi));
        stats.bounds = Some(match stats.bounds {
            None => [lo.to_array(), hi.to_array()],
            Some([a, c]) => [DVec3::from(a).min(lo).to_array(), DVec3::from(c).max(hi).to_array()],
        });
    }
}

fn name_of(m: &Medium, i: usize) -> String {
    match m {
        Medium::Homogeneous(HomogeneousMedium { name, .. }) | Medium::Vdb(VdbMedium { name, .. }) => name.clone().unwrap_or_else(|| format!("media[{i}]")),
    }
}

/// `(Kt, albedo, emission)` per band of homogeneous medium `media[i]` of `scene` (validation
/// guarantees one of the pairs; a scene built in code without one is an error, not a panic).
pub(crate) fn homogeneous_coefficients(scene: &LoadedScene, i: usize, h: &HomogeneousMedium, nb: usize) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>), MediaError> {
    h.coefficients(nb).ok_or_else(|| MediaError::Scene(zonal_scene::SceneError::new(&scene.path, format!("media[{i}]"), "give kt and albedo, or ka and ks")))
}

/// Builds the zones of every medium of `scene` into `e` (grid, zone arrays, cell lookup); the
/// patch arrays are left untouched.
///
/// The zone grid's memory (per cell: `4 nb` integrals of 8 B, its zone index, and per zone its
/// coefficients) is predicted and checked against `budget` before the grid is filled.
pub fn build(scene: &LoadedScene, e: &mut Elements, budget: &zonal_core::memory::Budget) -> Result<MediaStats, MediaError> {
    let s = &scene.scene;
    let nb = scene.band_count();
    let d = &s.discretisation;
    let mut stats = MediaStats { kt_integral_input: vec![0.0; nb], kt_integral_zones: vec![0.0; nb], kt_integral_left_out: vec![0.0; nb], ..Default::default() };
    e.grid = None;
    e.zone_cell.clear();
    e.zone_kt.clear();
    e.zone_albedo.clear();
    e.zone_emission.clear();
    e.zone_volume.clear();
    e.cell_zone.clear();
    if s.media.is_empty() {
        stats.no_zones_because = Some("the scene has no media".into());
        return Ok(stats);
    }
    let mut src = Sources { nb, boxes: vec![], coef: vec![] };
    for (i, m) in s.media.iter().enumerate() {
        let mut ms = MediumStats { name: name_of(m, i), kt_integral: vec![0.0; nb], ..Default::default() };
        match m {
            Medium::Homogeneous(h) => {
                ms.kind = "homogeneous";
                let (ktv, alv, ev) = homogeneous_coefficients(scene, i, h, nb)?;
                if ktv.iter().any(|&t| t > 0.0) {
                    src.push(DVec3::from(h.min), DVec3::from(h.max), |b| ktv[b], |b| alv[b], |b| ev[b], &mut ms);
                }
            }
            Medium::Vdb(v) => {
                ms.kind = "vdb";
                let path = scene.resolve(&v.file);
                ms.file = Some(path.clone());
                let at = AxisPlacement::new(&v.placement).map_err(|message| MediaError::Scene(zonal_scene::SceneError::new(&scene.path, format!("media[{i}].placement"), message)))?;
                vdb_medium(&path, &at, v, &mut src, &mut ms)?;
            }
        }
        for b in 0..nb {
            stats.kt_integral_input[b] += ms.kt_integral[b];
        }
        stats.media.push(ms);
    }
    if src.boxes.is_empty() {
        stats.no_zones_because = Some("every medium is vacuum (Kt 0, or every voxel below vacuum_below)".into());
        return Ok(stats);
    }
    let rule = match (&s.media[..], stats.media[0].voxel) {
        ([Medium::Homogeneous(HomogeneousMedium { .. })], _) => CellRule::FitBox,
        ([Medium::Vdb(VdbMedium { .. })], Some(h)) => CellRule::Voxels(h),
        _ => CellRule::Cubic,
    };
    let grid = zone_grid(&src, d.zone_size.axes(), rule).map_err(|message| MediaError::Scene(zonal_scene::SceneError::new(&scene.path, "discretisation.zone_size", message)))?;
    let per_cell = (4 * nb as u64 * 8) + 4 + 4 + 8 + 3 * 8 * nb as u64;
    budget
        .check(zonal_core::memory::product(&[grid.cell_count() as u64, per_cell]), format!("the zone grid of {:?} cells ({per_cell} B each)", grid.dims))
        .map_err(|over| MediaError::Scene(zonal_scene::SceneError::new(&scene.path, "discretisation.zone_size", format!("{over}: make zone_size larger (cells grow as 1 / (dx dy dz))"))))?;
    let acc = resample(&grid, &src);
    // Cells into zones (x fastest), vacuum left out.
    let cells = grid.cell_count();
    let v = grid.cell_volume();
    e.cell_zone = vec![VACUUM; cells];
    for c in 0..cells {
        let a = &acc[c * 4 * nb..(c + 1) * 4 * nb];
        let (kt, ks, ka, kae) = (&a[..nb], &a[nb..2 * nb], &a[2 * nb..3 * nb], &a[3 * nb..]);
        // A cell no source reaches is vacuum even when vacuum_kt is 0.
        if kt.iter().all(|&x| x <= 0.0 || x / v < d.vacuum_kt) {
            stats.empty_zones_left_out += 1;
            for (l, x) in stats.kt_integral_left_out.iter_mut().zip(kt) {
                *l += x;
            }
            continue;
        }
        e.cell_zone[c] = e.zone_cell.len() as u32;
        e.zone_cell.push(c as u32);
        e.zone_volume.push(v);
        for b in 0..nb {
            e.zone_kt.push(kt[b] / v);
            e.zone_albedo.push(if kt[b] > 0.0 { (ks[b] / kt[b]).clamp(0.0, 1.0) } else { 0.0 });
            e.zone_emission.push(if ka[b] > 0.0 { kae[b] / ka[b] } else { 0.0 });
            stats.kt_integral_zones[b] += kt[b];
        }
    }
    stats.zones = e.zone_cell.len() as u64;
    if stats.zones == 0 {
        e.cell_zone.clear();
        stats.no_zones_because = Some(format!("every cell has Kt below discretisation.vacuum_kt = {}", d.vacuum_kt));
        return Ok(stats);
    }
    e.grid = Some(grid);
    stats.grid = Some(grid);
    Ok(stats)
}

/// `ceil(len / cell)` with a relative slack of 1e-9, at least 1.
fn divisions(len: f64, cell: f64) -> f64 {
    ((len / cell) * (1.0 - 1e-9)).ceil().max(1.0)
}

/// How [`zone_grid`] sizes its cells.
enum CellRule {
    /// Cells of `zone_size` (per axis).
    Cubic,
    /// Shrunk per axis so whole cells span the one box.
    FitBox,
    /// Per axis, a whole number of (placed) voxels of this size when `zone_size` along it is one up to 1e-6.
    Voxels(f64),
}

/// The grid rule of the crate docs, per axis: `zone_size[a]` is the cell edge along axis `a`.
fn zone_grid(src: &Sources, zone_size: [f64; 3], rule: CellRule) -> Result<ZoneGrid, String> {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &(a, b) in &src.boxes {
        lo = lo.min(a);
        hi = hi.max(b);
    }
    let ext = hi - lo;
    let mut dims = [0u32; 3];
    let mut cell = zone_size.map(|z| match rule {
        CellRule::Voxels(h) if ((z / h).round() - z / h).abs() <= 1e-6 * (z / h) && z >= 0.5 * h => (z / h).round() * h,
        _ => z,
    });
    let mut total = 1f64;
    for a in 0..3 {
        let n = divisions(ext[a], cell[a]);
        total *= n;
        if total > MAX_CELLS as f64 {
            let shown = if zone_size[0] == zone_size[1] && zone_size[1] == zone_size[2] { format!("{}", zone_size[0]) } else { format!("{zone_size:?}") };
            return Err(format!("the media span {:?} m, which at zone_size {shown} m is more than {MAX_CELLS} cells: make zone_size larger", ext.to_array()));
        }
        dims[a] = n as u32;
        if matches!(rule, CellRule::FitBox) {
            cell[a] = ext[a] / n;
        }
    }
    Ok(ZoneGrid { origin: lo.to_array(), cell, dims })
}

/// Per cell, `4 * nb` integrals over the cell: Kt dV, Ks dV, Ka dV, Ka E dV.
fn resample(grid: &ZoneGrid, src: &Sources) -> Vec<f64> {
    let nb = src.nb;
    let mut acc = vec![0.0; grid.cell_count() * 4 * nb];
    let mut ov: [Vec<(u32, f64)>; 3] = [vec![], vec![], vec![]];
    for (s, &(lo, hi)) in src.boxes.iter().enumerate() {
        for a in 0..3 {
            overlaps(lo[a], hi[a], grid.origin[a], grid.cell[a], grid.dims[a], &mut ov[a]);
        }
        let c = &src.coef[s * 4 * nb..(s + 1) * 4 * nb];
        for &(k, lz) in &ov[2] {
            for &(j, ly) in &ov[1] {
                for &(i, lx) in &ov[0] {
                    let w = lx * ly * lz;
                    let cell = grid.linear(i, j, k) as usize;
                    let dst = &mut acc[cell * 4 * nb..(cell + 1) * 4 * nb];
                    for (d, &x) in dst.iter_mut().zip(c) {
                        *d += x * w;
                    }
                }
            }
        }
    }
    acc
}

/// The cells `[origin + i cell, origin + (i + 1) cell]` that `[lo, hi]` overlaps, with the overlap
/// lengths. Overlaps shorter than 1e-10 cells, the rounding slivers where a box edge lies on a cell
/// boundary, are dropped; the last cell takes any part of the box past the grid's end (at most the
/// 1e-9 slack of [`divisions`]), so that the overlaps sum to the box's length.
fn overlaps(lo: f64, hi: f64, origin: f64, cell: f64, n: u32, out: &mut Vec<(u32, f64)>) {
    out.clear();
    let (u0, u1) = ((lo - origin) / cell, (hi - origin) / cell);
    let i0 = (u0.floor().max(0.0) as u32).min(n - 1);
    let i1 = ((u1.ceil() - 1.0).max(0.0) as u32).min(n - 1);
    for i in i0..=i1 {
        let a = if i == 0 { lo } else { lo.max(origin + i as f64 * cell) };
        let b = if i == n - 1 { hi } else { hi.min(origin + (i + 1) as f64 * cell) };
        let len = b - a;
        if len > 1e-10 * cell {
            out.push((i, len));
        }
    }
}

/// Reads one grid for a mapping, checks its values and that it shares the Kt grid's map.
fn mapped_grid(f: &mut VdbFile, name: &str, kt_map: Option<&vdb::IndexMap>, ms: &mut MediumStats) -> Result<FloatGrid, MediaError> {
    let g = f.read_float_grid(name)?;
    let gerr = |message: String| MediaError::Grid { file: f.path().to_path_buf(), grid: name.to_string(), message };
    if let Some(it) = g.items.iter().find(|it| it.value.is_nan() || it.value < 0.0) {
        return Err(gerr(format!("value {} at voxel {:?}: a grid mapped to Kt, albedo or emission must be finite and at least 0", it.value, it.index)));
    }
    if let Some(m) = kt_map {
        if g.map != *m {
            return Err(gerr(format!("its transform {:?} differs from the Kt grid's {m:?}: grids of one medium must share voxels", g.map)));
        }
    }
    if !ms.voxels_read.iter().any(|(n, _)| n == name) {
        ms.voxels_read.push((name.to_string(), g.active_voxels()));
    }
    Ok(g)
}

/// Per band: a constant, or a sampler and a scale.
enum BandValue {
    Constant(Vec<f64>),
    Grids(Vec<(std::rc::Rc<Sampler>, f64)>),
}

impl BandValue {
    fn get(&self, b: usize, ijk: [i32; 3]) -> f64 {
        match self {
            BandValue::Constant(v) => v[b],
            BandValue::Grids(g) => g[b].1 * g[b].0.get(ijk) as f64,
        }
    }
    fn is_constant(&self) -> bool {
        matches!(self, BandValue::Constant(_))
    }
}

fn band_value(f: &mut VdbFile, v: &GridValue, nb: usize, kt_map: &vdb::IndexMap, ms: &mut MediumStats) -> Result<BandValue, MediaError> {
    Ok(match v {
        GridValue::Constant(c) => BandValue::Constant(c.resolve(nb)),
        GridValue::Grid(gs) => {
            let s = std::rc::Rc::new(mapped_grid(f, &gs.grid, Some(kt_map), ms)?.sampler());
            BandValue::Grids((0..nb).map(|b| (s.clone(), gs.scale.get(b))).collect())
        }
        GridValue::Grids(gs) => {
            let mut out = Vec::with_capacity(nb);
            for b in 0..nb {
                out.push((std::rc::Rc::new(mapped_grid(f, &gs.grids[b], Some(kt_map), ms)?.sampler()), gs.scale.get(b)));
            }
            BandValue::Grids(out)
        }
    })
}

/// A VDB medium's grids, read and checked: what [`build`] and [`fine::FineMedium::from_scene`]
/// both visit voxel by voxel, so that the two read a medium by the same rules.
struct VdbSource<'s> {
    path: PathBuf,
    albedo_spec: &'s GridValue,
    /// The Kt grid (raw values; Kt in band b is `kscale[b] * raw`).
    ktg: FloatGrid,
    alb: BandValue,
    emi: BandValue,
    /// Radiance per unit length (`radiance`), added to `emi` as `pi L / Ka`.
    rad: BandValue,
    /// The blackbody field, if any, added like `rad`.
    bb: Option<BlackbodyField>,
    /// `cycles_bounds`, if any: its blocks and radiance, added like `rad`.
    bounds: Option<CyclesRegion>,
    kscale: Vec<f64>,
    /// Albedo or emission vary per voxel: tiles are visited voxel by voxel.
    expand: bool,
    vacuum_below: f64,
    /// `box` or `trilinear`.
    interpolation: zonal_scene::Interpolation,
    /// Point lookup into `ktg`, made when first needed.
    kt_lookup: std::cell::OnceCell<Sampler>,
}

/// Edge of Cycles' volume-bounds blocks in voxels: OpenVDB's leaf nodes (`LeafNode::DIM`).
pub const CYCLES_BLOCK: i32 = 8;

/// The blocks of Cycles' volume bounds (`VolumeMeshBuilder`: the seed voxels' topology, dilated
/// `padding` times to face neighbours, meshed as whole leaf nodes): block `b` (index `b` per
/// axis, voxels `8 b ..= 8 b + 7`) is in when some seed box, `[lo, hi]` in inclusive voxel
/// indices, lies within L1 distance `padding` of its voxels. Exact for any padding (n face
/// dilations reach the voxels within L1 distance n).
pub fn cycles_blocks(seeds: impl IntoIterator<Item = ([i32; 3], [i32; 3])>, padding: u32) -> std::collections::BTreeSet<[i32; 3]> {
    let p = padding as i64;
    let n = CYCLES_BLOCK as i64;
    let mut out = std::collections::BTreeSet::new();
    for (lo, hi) in seeds {
        let (lo, hi) = (lo.map(|x| x as i64), hi.map(|x| x as i64));
        let b0: [i64; 3] = std::array::from_fn(|a| (lo[a] - p).div_euclid(n));
        let b1: [i64; 3] = std::array::from_fn(|a| (hi[a] + p).div_euclid(n));
        for bz in b0[2]..=b1[2] {
            for by in b0[1]..=b1[1] {
                for bx in b0[0]..=b1[0] {
                    let b = [bx, by, bz];
                    // L1 gap between the seed box and the block's voxels.
                    let gap: i64 = (0..3).map(|a| (b[a] * n - hi[a]).max(lo[a] - (b[a] * n + n - 1)).max(0)).sum();
                    if gap <= p {
                        out.insert(b.map(|x| x as i32));
                    }
                }
            }
        }
    }
    out
}

/// A medium's `cycles_bounds`: the blocks and the radiance inside them.
struct CyclesRegion {
    blocks: std::collections::HashSet<[i32; 3]>,
    radiance: Vec<f64>,
}

impl CyclesRegion {
    /// True when voxel `ijk` is inside a block.
    fn contains(&self, ijk: [i32; 3]) -> bool {
        self.blocks.contains(&ijk.map(|c| c.div_euclid(CYCLES_BLOCK)))
    }

    /// Every voxel of every block, in no particular order.
    fn voxels(&self) -> impl Iterator<Item = [i32; 3]> + '_ {
        let n = CYCLES_BLOCK;
        self.blocks.iter().flat_map(move |b| (0..n * n * n).map(move |v| [b[0] * n + v % n, b[1] * n + (v / n) % n, b[2] * n + v / (n * n)]))
    }

    /// Inclusive voxel-index box of the blocks.
    fn index_box(&self) -> Option<([i64; 3], [i64; 3])> {
        let n = CYCLES_BLOCK as i64;
        let mut it = self.blocks.iter();
        let first = it.next()?.map(|x| x as i64);
        let (mut lo, mut hi) = (first, first);
        for b in it {
            for a in 0..3 {
                lo[a] = lo[a].min(b[a] as i64);
                hi[a] = hi[a].max(b[a] as i64);
            }
        }
        Some((lo.map(|x| x * n), hi.map(|x| x * n + n - 1)))
    }

    /// The radiance in band `b` at voxel `ijk`.
    fn radiance(&self, b: usize, ijk: [i32; 3]) -> f64 {
        if self.contains(ijk) {
            self.radiance[b]
        } else {
            0.0
        }
    }
}

/// A medium's `blackbody`: its temperature grid and Cycles' settings.
struct BlackbodyField {
    grid: String,
    temperature: Sampler,
    spec: zonal_scene::Temperature,
    intensity: f64,
    tint: [f64; 3],
    table: blackbody::ColourTable,
}

impl BlackbodyField {
    fn radiance(&self, ijk: [i32; 3]) -> [f64; 3] {
        self.table.radiance(self.spec.kelvin(self.temperature.get(ijk) as f64), self.intensity, self.tint)
    }
}

impl<'s> VdbSource<'s> {
    /// Reads the Kt grid and the grids albedo and emission map (each checked, see [`mapped_grid`]).
    fn open(f: &mut VdbFile, v: &'s VdbMedium, nb: usize, ms: &mut MediumStats) -> Result<Self, MediaError> {
        let ktg = mapped_grid(f, &v.kt.grid, None, ms)?;
        let map = ktg.map;
        let alb = band_value(f, &v.albedo, nb, &map, ms)?;
        let emi = band_value(f, &v.emission, nb, &map, ms)?;
        let rad = band_value(f, &v.radiance, nb, &map, ms)?;
        let bb = match &v.blackbody {
            None => None,
            Some(b) => {
                let g = mapped_grid(f, &b.temperature.grid, Some(&map), ms)?;
                Some(BlackbodyField {
                    grid: b.temperature.grid.clone(),
                    temperature: g.sampler(),
                    spec: b.temperature.clone(),
                    intensity: b.intensity,
                    tint: [b.tint.get(0), b.tint.get(1), b.tint.get(2)],
                    table: blackbody::ColourTable::new(),
                })
            }
        };
        let kscale: Vec<f64> = v.kt.scale.resolve(nb);
        let bounds = match &v.cycles_bounds {
            None => None,
            Some(cb) => {
                if kscale.iter().all(|&s| s == 0.0) {
                    return Err(MediaError::Grid {
                        file: f.path().to_path_buf(),
                        grid: v.kt.grid.clone(),
                        message: "cycles_bounds emits, but the kt scale is 0 in every band, so the medium absorbs nothing: give kt a scale above 0".into(),
                    });
                }
                let mut seeds = vec![];
                for g in &cb.grids {
                    let grid = mapped_grid(f, &g.grid, Some(&map), ms)?;
                    seeds.extend(grid.items.iter().filter(|it| it.value as f64 > g.above).map(|it| (it.index, it.index.map(|x| x + it.size - 1))));
                }
                let blocks = cycles_blocks(seeds, cb.padding);
                ms.cycles_bounds_blocks = blocks.len() as u64;
                let mut radiance = cb.radiance.resolve(nb);
                if let Some(bb) = &cb.blackbody {
                    // Validation allows a blackbody with three bands only.
                    let l = blackbody::radiance(bb.temperature, bb.intensity, [0, 1, 2].map(|b| bb.tint.get(b)));
                    for (r, x) in radiance.iter_mut().zip(l) {
                        *r += x;
                    }
                }
                Some(CyclesRegion { blocks: blocks.into_iter().collect(), radiance })
            }
        };
        let expand = !(alb.is_constant() && emi.is_constant() && rad.is_constant() && bb.is_none() && bounds.is_none());
        Ok(VdbSource { path: f.path().to_path_buf(), albedo_spec: &v.albedo, ktg, alb, emi, rad, bb, bounds, kscale, expand, vacuum_below: v.vacuum_below, interpolation: v.interpolation, kt_lookup: Default::default() })
    }

    /// Counts the emitting voxels of the radiance and blackbody grids that no kept Kt voxel
    /// carries (outside the Kt grid's active voxels, or at raw 0 with `vacuum_below` 0).
    fn count_left_out_emission(&self, ms: &mut MediumStats) {
        if self.rad.is_constant() && self.bb.is_none() {
            return;
        }
        let kt = self.kt_sampler();
        let mut seen = std::collections::HashSet::new();
        let mut visit = |it: &vdb::Item, emits: &dyn Fn([i32; 3]) -> bool| {
            for dk in 0..it.size {
                for dj in 0..it.size {
                    for di in 0..it.size {
                        let ijk = [it.index[0] + di, it.index[1] + dj, it.index[2] + dk];
                        let kept = kt.active(ijk).is_some_and(|raw| self.kept_raw(raw as f64, true).is_some());
                        if !kept && emits(ijk) && seen.insert(ijk) {
                            ms.emitting_voxels_left_out += 1;
                        }
                    }
                }
            }
        };
        let nb = self.kscale.len();
        if let BandValue::Grids(g) = &self.rad {
            for (s, _) in g {
                for it in s.items() {
                    visit(&it, &|ijk| (0..nb).any(|b| self.rad.get(b, ijk) > 0.0));
                }
            }
        }
        if let Some(bb) = &self.bb {
            for it in bb.temperature.items() {
                visit(&it, &|ijk| bb.radiance(ijk).iter().any(|&x| x > 0.0));
            }
        }
    }

    /// Point lookup into the Kt grid.
    fn kt_sampler(&self) -> &Sampler {
        self.kt_lookup.get_or_init(|| self.ktg.sampler())
    }

    /// The raw Kt value a voxel of raw value `raw` is kept at, or `None` when it is vacuum:
    /// below `vacuum_below`, 0, or every scale 0, unless it `emits`, when a value below
    /// `vacuum_below` is raised to it (a raw 0 with `vacuum_below` 0 stays vacuum).
    fn kept_raw(&self, raw: f64, emits: bool) -> Option<f64> {
        if self.kscale.iter().all(|&s| s == 0.0) {
            return None;
        }
        if raw >= self.vacuum_below && raw != 0.0 {
            Some(raw)
        } else if emits && self.vacuum_below > 0.0 {
            Some(self.vacuum_below)
        } else {
            None
        }
    }

    /// An active item of the Kt grid that is kept: by its own value, or a voxel that emits.
    fn kept(&self, it: &vdb::Item) -> bool {
        self.kept_raw(it.value as f64, it.size == 1 && self.emits(it.index)).is_some()
    }

    /// True when voxel `ijk` has radiance or blackbody emission in some band.
    fn emits(&self, ijk: [i32; 3]) -> bool {
        let nb = self.kscale.len();
        (0..nb).any(|b| self.rad.get(b, ijk) > 0.0)
            || self.bb.as_ref().is_some_and(|bb| bb.radiance(ijk).iter().any(|&x| x > 0.0))
            || self.bounds.as_ref().is_some_and(|r| r.contains(ijk) && r.radiance.iter().any(|&x| x > 0.0))
    }

    /// Radiance per unit length of `cycles_bounds` in band `b` at voxel `ijk` (0 outside).
    fn bounds_radiance(&self, b: usize, ijk: [i32; 3]) -> f64 {
        self.bounds.as_ref().map_or(0.0, |r| r.radiance(b, ijk))
    }

    /// Inclusive voxel-index box of what `visit` may keep: the Kt grid's kept items and the
    /// blocks of `cycles_bounds`; `None` when there is nothing.
    fn kept_index_box(&self) -> Option<([i64; 3], [i64; 3])> {
        let (mut ilo, mut ihi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for it in self.ktg.items.iter().filter(|it| self.kept(it)) {
            for a in 0..3 {
                ilo[a] = ilo[a].min(it.index[a] as i64);
                ihi[a] = ihi[a].max(it.index[a] as i64 + it.size as i64 - 1);
            }
        }
        if let Some((lo, hi)) = self.bounds.as_ref().and_then(|r| r.index_box()) {
            for a in 0..3 {
                ilo[a] = ilo[a].min(lo[a]);
                ihi[a] = ihi[a].max(hi[a]);
            }
        }
        (ilo[0] <= ihi[0]).then_some((ilo, ihi))
    }

    /// Emission E in band `b` of `emission` E grid value `e` plus radiance `l` (of `radiance` and
    /// `blackbody`) as `pi l / ka`; refuses `l > 0` where `ka` is 0, naming the voxel `near`.
    fn emission_of(&self, b: usize, e: f64, l: f64, ka: f64, near: [i32; 3]) -> Result<f64, MediaError> {
        if l > 0.0 && ka <= 0.0 {
            return Err(MediaError::Grid {
                file: self.path.clone(),
                grid: self.bb.as_ref().map_or_else(|| "radiance".to_string(), |bb| bb.grid.clone()),
                message: format!(
                    "at voxel {near:?} the medium emits (radiance {l:.4e} in band {b}) but absorbs nothing (albedo 1 or Kt 0): zonal's zones emit in proportion to what they absorb (E = pi radiance / Ka); give the medium some absorption (an albedo below 1)"
                ),
            });
        }
        Ok(e + zonal_scene::emission_of_radiance(l, ka))
    }

    /// Emission E per band of voxel `ijk` kept at raw Kt value `raw` ([`Self::emission_of`]).
    fn emission_into(&self, ijk: [i32; 3], raw: f64, out: &mut [f64]) -> Result<(), MediaError> {
        let bb = self.bb.as_ref().map(|bb| bb.radiance(ijk));
        for (b, o) in out.iter_mut().enumerate() {
            let l = self.rad.get(b, ijk) + bb.map_or(0.0, |r| r[b]) + self.bounds_radiance(b, ijk);
            let ka = (1.0 - self.alb.get(b, ijk)).max(0.0) * self.kscale[b] * raw;
            *o = self.emission_of(b, self.emi.get(b, ijk), l, ka, ijk)?;
        }
        Ok(())
    }

    /// With `interpolation: trilinear`: calls `f(q, raw, row)` for every kept cell of half a voxel,
    /// `q` its index in half voxels (the cell spans `q / 2 - 1/2 .. q / 2` in index space), `raw`
    /// the Kt grid interpolated trilinearly between voxel centres (0 outside the active voxels, as
    /// Cycles clips) at the cell's centre, `row` its `3 nb` coefficients (Kt, albedo, emission E),
    /// every grid interpolated the same way and blackbody emission taken from the interpolated
    /// temperature. A trilinear field's mean over such a cell is its centre value (the cell lies
    /// inside one interpolation cell), so Kt, albedo and radiance are exact cell means; Kt's
    /// integral is the Kt grid's sum times the voxel volume. Returns the Kt grid's voxels kept
    /// and left out as by `box` (for the report).
    fn visit_trilinear(&self, mut f: impl FnMut([i64; 3], &[f64]) -> Result<(), MediaError>, ms: &mut MediumStats) -> Result<(u64, u64), MediaError> {
        let nb = self.kscale.len();
        let kt = self.kt_sampler();
        // Voxels whose half-voxel cells the interpolated field can reach: the active voxels of
        // every grid that makes light or matter, and their 26 neighbours.
        let mut near: std::collections::HashSet<[i32; 3]> = std::collections::HashSet::new();
        let mut add = |it: &vdb::Item| {
            for dk in -1..=it.size {
                for dj in -1..=it.size {
                    for di in -1..=it.size {
                        near.insert([it.index[0] + di, it.index[1] + dj, it.index[2] + dk]);
                    }
                }
            }
        };
        for it in kt.items() {
            add(&it);
        }
        if let Some(bb) = &self.bb {
            for it in bb.temperature.items() {
                add(&it);
            }
        }
        if let BandValue::Grids(g) = &self.rad {
            for (smp, _) in g {
                for it in smp.items() {
                    add(&it);
                }
            }
        }
        // The voxels of Cycles' bounds emit whatever the grids hold there.
        if let Some(r) = &self.bounds {
            near.extend(r.voxels());
        }
        let mut near: Vec<[i32; 3]> = near.into_iter().collect();
        near.sort_unstable();
        let lerp = |value: &dyn Fn([i32; 3]) -> f64, p: [f64; 3]| -> f64 {
            let i0 = p.map(|x| x.floor() as i32);
            let t = [0, 1, 2].map(|a| p[a] - i0[a] as f64);
            let mut v = 0.0;
            for c in 0..8 {
                let o = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
                let w: f64 = (0..3).map(|a| if o[a] == 1 { t[a] } else { 1.0 - t[a] }).product();
                if w > 0.0 {
                    v += w * value([i0[0] + o[0], i0[1] + o[1], i0[2] + o[2]]);
                }
            }
            v
        };
        let band = |bv: &BandValue, b: usize, p: [f64; 3]| -> f64 {
            match bv {
                BandValue::Constant(c) => c[b],
                BandValue::Grids(g) => g[b].1 * lerp(&|ijk| g[b].0.get(ijk) as f64, p),
            }
        };
        let (mut row, mut l) = (vec![0.0; 3 * nb], vec![0.0; nb]);
        for c in near {
            for k in 0..8 {
                let q = [2 * c[0] as i64 + (k & 1), 2 * c[1] as i64 + ((k >> 1) & 1), 2 * c[2] as i64 + ((k >> 2) & 1)];
                // The cell's centre in index space.
                let p = q.map(|x| x as f64 / 2.0 - 0.25);
                let raw = lerp(&|ijk| kt.get(ijk) as f64, p);
                let l_bb = self.bb.as_ref().map(|bb| {
                    let t = lerp(&|ijk| bb.spec.kelvin(bb.temperature.get(ijk) as f64), p);
                    bb.table.radiance(t, bb.intensity, bb.tint)
                });
                for (b, x) in l.iter_mut().enumerate() {
                    // Cycles' bounds emit a constant inside their blocks (the cell lies in voxel c).
                    *x = band(&self.rad, b, p) + l_bb.map_or(0.0, |r| r[b]) + self.bounds_radiance(b, c);
                }
                let emits = l.iter().any(|&x| x > 0.0);
                let Some(kept) = self.kept_raw(raw, emits) else { continue };
                if kept != raw {
                    ms.emitting_voxels_raised += 1;
                }
                for b in 0..nb {
                    row[b] = self.kscale[b] * kept;
                    let om = band(&self.alb, b, p);
                    if om > 1.0 + 1e-12 {
                        return Err(MediaError::Grid { file: self.path.clone(), grid: "albedo".into(), message: format!("albedo {om} > 1 near voxel {c:?} (band {b}): lower the albedo scale") });
                    }
                    row[nb + b] = om.min(1.0);
                    let ka = (1.0 - row[nb + b]).max(0.0) * row[b];
                    row[2 * nb + b] = self.emission_of(b, band(&self.emi, b, p), l[b], ka, c)?;
                }
                f(q, &row)?;
            }
        }
        let (mut kept, mut vacuum) = (0u64, 0u64);
        for it in &self.ktg.items {
            let n3 = (it.size as u64).pow(3);
            if self.kept_raw(it.value as f64, false).is_some() {
                kept += n3;
            } else {
                vacuum += n3;
            }
        }
        Ok((kept, vacuum))
    }

    /// Calls `f(ijk, size, raw)` for every kept voxel, or for a whole tile (`size` > 1) when
    /// albedo and emission are constant; refuses an albedo above 1. Returns the voxels kept and
    /// the voxels left out as vacuum (tiles counted as the voxels they cover).
    fn visit(&self, mut f: impl FnMut([i32; 3], i32, f64) -> Result<(), MediaError>, ms: &mut MediumStats) -> Result<(u64, u64), MediaError> {
        let (mut kept, mut vacuum) = (0u64, 0u64);
        let nb = self.kscale.len();
        let mut one = |ijk: [i32; 3], size: i32, raw: f64| -> Result<(), MediaError> {
            for b in 0..nb {
                let om = self.alb.get(b, ijk);
                if om > 1.0 {
                    return Err(MediaError::Grid {
                        file: self.path.clone(),
                        grid: match self.albedo_spec {
                            GridValue::Grid(g) => g.grid.clone(),
                            GridValue::Grids(g) => g.grids[b].clone(),
                            GridValue::Constant(_) => String::new(),
                        },
                        message: format!("albedo {om} > 1 at voxel {ijk:?} (band {b}): lower the albedo scale"),
                    });
                }
            }
            f(ijk, size, raw)
        };
        for it in &self.ktg.items {
            let n3 = (it.size as u64).pow(3);
            if !self.kept(it) {
                vacuum += n3;
                continue;
            }
            let raw = self.kept_raw(it.value as f64, true).expect("kept");
            if raw != it.value as f64 {
                ms.emitting_voxels_raised += 1;
            }
            kept += n3;
            if it.size > 1 && self.expand {
                // Other grids may vary inside the tile: take it voxel by voxel.
                for dk in 0..it.size {
                    for dj in 0..it.size {
                        for di in 0..it.size {
                            one([it.index[0] + di, it.index[1] + dj, it.index[2] + dk], 1, raw)?;
                        }
                    }
                }
            } else {
                one(it.index, it.size, raw)?;
            }
        }
        // The voxels of Cycles' bounds that no kept Kt item holds: empty (raw 0) or below
        // `vacuum_below`, kept at `vacuum_below` so that they emit. (With bounds, `expand` is
        // set, so kept tiles were visited voxel by voxel.)
        if let Some(r) = &self.bounds {
            let kt = self.kt_sampler();
            let mut extra: Vec<[i32; 3]> = r
                .voxels()
                .filter(|&ijk| {
                    let raw = kt.active(ijk);
                    // Kept above already: an active voxel kept by its own value, or a single voxel that emits.
                    !raw.is_some_and(|raw| self.kept_raw(raw as f64, false).is_some() || self.ktg_single(ijk))
                })
                .collect();
            extra.sort_unstable();
            for ijk in extra {
                let raw = kt.get(ijk) as f64;
                let Some(k) = self.kept_raw(raw, true) else { continue };
                ms.emitting_voxels_raised += 1;
                one(ijk, 1, k)?;
            }
        }
        Ok((kept, vacuum))
    }

    /// True when voxel `ijk` is a single active voxel (not inside a tile) of the Kt grid.
    fn ktg_single(&self, ijk: [i32; 3]) -> bool {
        self.kt_sampler().is_voxel(ijk)
    }
}

fn vdb_medium(path: &std::path::Path, at: &AxisPlacement, v: &VdbMedium, src: &mut Sources, ms: &mut MediumStats) -> Result<(), MediaError> {
    let nb = src.nb;
    let mut f = VdbFile::open(path)?;
    let vs = VdbSource::open(&mut f, v, nb, ms)?;
    vs.count_left_out_emission(ms);
    let map = vs.ktg.map;
    if map.scale.iter().all(|&x| x == map.scale[0]) {
        ms.voxel = Some(map.scale[0] * at.scale);
    }
    let scale = DVec3::from(map.scale);
    let trans = DVec3::from(map.translation);
    let mut e = vec![0.0; nb];
    let mut counts = MediumStats::default();
    if vs.interpolation == zonal_scene::Interpolation::Trilinear {
        let (kept, vacuum) = vs.visit_trilinear(
            |q, row| {
                let ilo = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64) * 0.5 - 0.5;
                let (lo, hi) = at.map_box(ilo * scale + trans, (ilo + 0.5) * scale + trans);
                src.push(lo, hi, |b| row[b], |b| row[nb + b], |b| row[2 * nb + b], ms);
                Ok(())
            },
            &mut counts,
        )?;
        ms.voxels_kept += kept;
        ms.voxels_vacuum += vacuum;
        ms.emitting_voxels_raised += counts.emitting_voxels_raised;
        return Ok(());
    }
    let (kept, vacuum) = vs.visit(
        |ijk, size, raw| {
            // Voxel ijk spans ijk +- 0.5 in index space.
            let ilo = DVec3::new(ijk[0] as f64, ijk[1] as f64, ijk[2] as f64) - 0.5;
            let (lo, hi) = at.map_box(ilo * scale + trans, (ilo + size as f64) * scale + trans);
            vs.emission_into(ijk, raw, &mut e)?;
            src.push(lo, hi, |b| vs.kscale[b] * raw, |b| vs.alb.get(b, ijk), |b| e[b], ms);
            Ok(())
        },
        &mut counts,
    )?;
    ms.emitting_voxels_raised += counts.emitting_voxels_raised;
    ms.voxels_kept += kept;
    ms.voxels_vacuum += vacuum;
    Ok(())
}

#[cfg(test)]
mod tests;
