//! Reading OpenVDB float grids with vdb-rs 0.6, defensively.
//!
//! vdb-rs reads every float grid of Blender 5's smoke and fire caches correctly (Blosc, Zip and
//! None compression; Full and Half precision), but it
//! - returns an *empty* grid without error for vector grids such as `velocity`, so the value type
//!   is checked from the grid's type name (`Tree_float_5_4_3[_HalfFloat]`) before reading;
//! - panics on transform maps other than uniform scale / scale-translate, on multi-buffer trees and
//!   on some corrupt data, and reaches `todo!()` on file versions before 216; every call therefore
//!   runs under [`guarded`], which turns a panic into an error naming the file and grid;
//! - does not check the magic bytes (its check compares against a byte-swapped constant), so
//!   [`VdbFile::open`] checks them itself;
//! - drops root-level tiles silently, so the active-voxel count read is compared with the file's
//!   own `file_voxel_count` metadata where present.
//!
//! Before vdb-rs sees the bytes, [`crate::vdb_check`] walks the file's structure the way vdb-rs
//! will and checks every declared size (names, metadata, counts, compressed blocks, Blosc
//! headers) against the bytes left and sane limits, so that a corrupt or hostile file is refused
//! with a message instead of a huge allocation (an abort) or a vdb-rs panic; `guarded` stays as the
//! last line of defence.
//!
//! Its types use its own glam (0.24); they are converted to plain arrays here and go no further.
//!
//! Index space: OpenVDB voxel `ijk` is centred on `ijk` and spans `ijk +- 0.5`; a tile of `n^3`
//! voxels at origin `o` spans `o - 0.5 .. o + n - 0.5`. The map takes index to the grid's own
//! (domain-local) space: `local = index * scale + translation`.

use crate::MediaError;
use std::cell::Cell;
use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use crate::vdb_check;
use vdb_rs::{Map, VdbLevel, VdbReader};

thread_local! {
    static QUIET: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f`, turning a panic into `Err(message)` without printing the panic message (other threads'
/// panics, test failures included, still print). While `f` runs, logging is lowered to errors
/// only: vdb-rs warns once per grid about metadata it does not know (Blender's `__delayedload`),
/// which says nothing to our users.
pub fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                prev(info)
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    // Threads in `guarded` at once, and the level to restore when the last leaves.
    static LOG: std::sync::Mutex<(usize, log::LevelFilter)> = std::sync::Mutex::new((0, log::LevelFilter::Off));
    if let Ok(mut g) = LOG.lock() {
        if g.0 == 0 {
            g.1 = log::max_level();
            log::set_max_level(g.1.min(log::LevelFilter::Error));
        }
        g.0 += 1;
    }
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    if let Ok(mut g) = LOG.lock() {
        g.0 -= 1;
        if g.0 == 0 {
            log::set_max_level(g.1);
        }
    }
    QUIET.with(|q| q.set(was));
    r.map_err(|p| {
        p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into())
    })
}

/// One active element of a grid: a voxel (`size` 1) or a tile of `size^3` voxels at `index`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Item {
    /// Index of the voxel, or of the tile's minimum voxel.
    pub index: [i32; 3],
    /// Edge in voxels: 1, 8 (a leaf-sized tile) or 128.
    pub size: i32,
    /// The value.
    pub value: f32,
}

/// The index-to-local map of a grid: `local = index * scale + translation`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IndexMap {
    /// Voxel size per axis.
    pub scale: [f64; 3],
    /// Local position of index (0, 0, 0).
    pub translation: [f64; 3],
}

/// A float grid read from a VDB file.
#[derive(Clone, Debug)]
pub struct FloatGrid {
    /// Grid name.
    pub name: String,
    /// Index-to-local map.
    pub map: IndexMap,
    /// Active voxels and tiles.
    pub items: Vec<Item>,
}

/// Count and statistics of a grid's active values, tiles counted as the voxels they cover.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSummary {
    /// Active voxels.
    pub active_voxels: u64,
    /// Smallest value (NaN when empty).
    pub min: f64,
    /// Largest value (NaN when empty).
    pub max: f64,
    /// Mean over active voxels (NaN when empty).
    pub mean: f64,
}

impl FloatGrid {
    /// Active voxels, tiles counted as the voxels they cover.
    pub fn active_voxels(&self) -> u64 {
        self.items.iter().map(|i| (i.size as u64).pow(3)).sum()
    }

    /// Count, min, max and mean of the active values.
    pub fn summary(&self) -> GridSummary {
        let (mut n, mut sum, mut min, mut max) = (0u64, 0.0f64, f64::NAN, f64::NAN);
        for it in &self.items {
            let w = (it.size as u64).pow(3);
            let v = it.value as f64;
            n += w;
            sum += v * w as f64;
            min = if min.is_nan() { v } else { min.min(v) };
            max = if max.is_nan() { v } else { max.max(v) };
        }
        GridSummary { active_voxels: n, min, max, mean: if n == 0 { f64::NAN } else { sum / n as f64 } }
    }

    /// Point lookup by voxel index: the active voxel's or covering tile's value, else 0 (the
    /// background of a fog volume).
    pub fn sampler(&self) -> Sampler {
        let mut s = Sampler::default();
        for it in &self.items {
            let [i, j, k] = it.index;
            match it.size {
                1 => s.voxels.insert([i, j, k], it.value),
                n => s.tiles.insert((n, [i.div_euclid(n), j.div_euclid(n), k.div_euclid(n)]), it.value),
            };
        }
        s.tile_sizes = {
            let mut t: Vec<i32> = s.tiles.keys().map(|k| k.0).collect();
            t.sort_unstable();
            t.dedup();
            t
        };
        s
    }
}

/// Value lookup by voxel index (see [`FloatGrid::sampler`]).
#[derive(Clone, Debug, Default)]
pub struct Sampler {
    voxels: HashMap<[i32; 3], f32>,
    tiles: HashMap<(i32, [i32; 3]), f32>,
    tile_sizes: Vec<i32>,
}

impl Sampler {
    /// The active voxels and tiles (in no particular order).
    pub fn items(&self) -> impl Iterator<Item = Item> + '_ {
        let voxels = self.voxels.iter().map(|(&index, &value)| Item { index, size: 1, value });
        let tiles = self.tiles.iter().map(|(&(n, t), &value)| Item { index: t.map(|c| c * n), size: n, value });
        voxels.chain(tiles)
    }

    /// The value at voxel `ijk`.
    pub fn get(&self, ijk: [i32; 3]) -> f32 {
        self.active(ijk).unwrap_or(0.0)
    }

    /// True when `ijk` is an active voxel held as a voxel (not inside a tile).
    pub fn is_voxel(&self, ijk: [i32; 3]) -> bool {
        self.voxels.contains_key(&ijk)
    }

    /// The value at voxel `ijk` if it is active (a voxel or inside a tile), else `None`.
    pub fn active(&self, ijk: [i32; 3]) -> Option<f32> {
        if let Some(&v) = self.voxels.get(&ijk) {
            return Some(v);
        }
        for &n in &self.tile_sizes {
            if let Some(&v) = self.tiles.get(&(n, ijk.map(|c| c.div_euclid(n)))) {
                return Some(v);
            }
        }
        None
    }
}

/// The file's bytes, shared between vdb-rs's cursor and our checks.
#[derive(Clone)]
struct Bytes(Arc<[u8]>);

impl AsRef<[u8]> for Bytes {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

/// An opened VDB file.
pub struct VdbFile {
    path: PathBuf,
    bytes: Bytes,
    layout: vdb_check::Layout,
    reader: VdbReader<Cursor<Bytes>>,
}

/// OpenVDB's magic number, the first 8 bytes of every file (little-endian int64).
const MAGIC: u64 = 0x5644_4220;

impl VdbFile {
    /// Reads and opens `path`, checking the magic bytes and the grid descriptors.
    pub fn open(path: &Path) -> Result<VdbFile, MediaError> {
        let err = |message: String| MediaError::File { file: path.to_path_buf(), message };
        let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read the VDB file: {e}")))?;
        Self::from_bytes(path, bytes)
    }

    /// Opens VDB data held in memory, as if read from `path` (for messages).
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<VdbFile, MediaError> {
        let err = |message: String| MediaError::File { file: path.to_path_buf(), message };
        if bytes.len() < 12 || u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) != MAGIC {
            return Err(err("not an OpenVDB file (bad magic bytes): give a .vdb file written by OpenVDB, e.g. a Blender fluid cache".into()));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if version < vdb_rs::OPENVDB_FILE_VERSION_GRID_INSTANCING {
            return Err(err(format!("OpenVDB file format version {version} is older than the oldest vdb-rs 0.6 reads (216): re-save it with OpenVDB 3 or newer")));
        }
        let layout = vdb_check::check_header(&bytes).map_err(err)?;
        let bytes = Bytes(Arc::from(bytes));
        let cursor = Cursor::new(bytes.clone());
        let reader = guarded(|| VdbReader::new(cursor))
            .map_err(|p| err(format!("vdb-rs could not read the file header (it panicked: {p}); the file is corrupt or uses a layout vdb-rs 0.6 does not support")))?
            .map_err(|e| err(format!("unreadable or corrupt VDB file header: {e} ({e:?})")))?;
        Ok(VdbFile { path: path.to_path_buf(), bytes, layout, reader })
    }

    /// The grids in the file, sorted by name.
    pub fn grid_names(&self) -> Vec<String> {
        let mut v = self.reader.available_grids();
        v.sort();
        v
    }

    /// The value type name of a grid (e.g. `Tree_float_5_4_3`), if the grid exists.
    pub fn grid_type(&self, name: &str) -> Option<&str> {
        self.reader.grid_descriptors.get(name).map(|d| d.grid_type.as_str())
    }

    /// Reads the float grid `name`. Refuses grids that are missing, not scalar float, instanced,
    /// with an unsupported map, or whose active-voxel count disagrees with the file's metadata.
    pub fn read_float_grid(&mut self, name: &str) -> Result<FloatGrid, MediaError> {
        let gerr = |message: String| MediaError::Grid { file: self.path.clone(), grid: name.to_string(), message };
        let Some(desc) = self.reader.grid_descriptors.get(name) else {
            return Err(gerr(format!("no such grid; the file has {:?}", self.grid_names())));
        };
        let ty = desc.grid_type.clone();
        if ty.contains("vec3") {
            return Err(gerr(format!(
                "is a vector grid ({ty}); only scalar float grids (Tree_float_5_4_3) can be mapped to Kt, albedo or emission (vdb-rs 0.6 also reads vector grids as empty)"
            )));
        }
        if ty != "Tree_float_5_4_3" && ty != "Tree_float_5_4_3_HalfFloat" {
            return Err(gerr(format!("has value type {ty}; only scalar float grids (Tree_float_5_4_3, full or half precision) are supported")));
        }
        if !desc.instance_parent.is_empty() {
            return Err(gerr(format!("is an instance of grid {:?}; map that grid instead", desc.instance_parent)));
        }
        let expected = match desc.meta_data.0.get("file_voxel_count") {
            Some(vdb_rs::MetadataValue::I64(n)) => Some(*n),
            _ => None,
        };
        let Some(gl) = self.layout.grids.iter().find(|g| g.name == name) else {
            return Err(gerr("vdb-rs lists this grid but our own walk over the file did not find it: the file is corrupt".into()));
        };
        vdb_check::check_grid(&self.bytes.0, gl).map_err(gerr)?;
        let reader = &mut self.reader;
        let grid = guarded(|| reader.read_grid::<f32>(name))
            .map_err(|p| gerr(format!("vdb-rs could not read it (it panicked: {p}); the file is corrupt or uses a transform or layout vdb-rs 0.6 does not support")))?
            .map_err(|e| gerr(format!("unreadable or corrupt grid data: {e} ({e:?})")))?;
        let map = match &grid.transform {
            Map::UniformScaleMap { scale_values: s, .. } => IndexMap { scale: [s.x, s.y, s.z], translation: [0.0; 3] },
            Map::ScaleTranslateMap { scale_values: s, translation: t, .. } => IndexMap { scale: [s.x, s.y, s.z], translation: [t.x, t.y, t.z] },
        };
        if !map.scale.iter().all(|s| s.is_finite() && *s > 0.0) || !map.translation.iter().all(|t| t.is_finite()) {
            return Err(gerr(format!("unsupported transform: voxel scale {:?}, translation {:?} (need positive, finite scales)", map.scale, map.translation)));
        }
        let items = guarded(|| {
            grid.iter()
                .map(|(p, v, level)| Item {
                    index: [p.x as i32, p.y as i32, p.z as i32],
                    size: match level {
                        VdbLevel::Voxel => 1,
                        VdbLevel::Node3 => 8,
                        VdbLevel::Node4 => 128,
                    },
                    value: v,
                })
                .collect::<Vec<_>>()
        })
        .map_err(|p| gerr(format!("vdb-rs could not walk its tree (it panicked: {p}); the file is corrupt")))?;
        let g = FloatGrid { name: name.to_string(), map, items };
        if let Some(n) = expected {
            if n != g.active_voxels() as i64 {
                return Err(gerr(format!(
                    "vdb-rs read {} active voxels but the file's metadata says {n} (root-level tiles, which vdb-rs drops, or corrupt data)",
                    g.active_voxels()
                )));
            }
        }
        Ok(g)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
