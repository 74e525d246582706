//! `zonal-mesh`: the scene's surfaces into patches, the surface elements of the zonal method.
//!
//! Overview:
//! - [`build`] turns every surface of a [`LoadedScene`] into patches and writes them, with their
//!   materials, into an [`Elements`]; it returns [`MeshStats`] for the stage report.
//! - [`PatchBuilder`] holds the growing patch arrays; [`PatchBuilder::parallelogram`] subdivides a
//!   quad (or a box face), [`PatchBuilder::triangle`] a mesh triangle.
//! - [`quad_divisions`] is the rule that keeps quad patches well shaped; [`vertex_patches`] is the
//!   vertex-to-patch adjacency the renderer uses to interpolate radiosity at vertices.
//!
//! Rules (what later stages may rely on):
//! - Every patch edge is at most `discretisation.patch_size` long.
//! - Quads and box faces become `na x nb` congruent parallelograms whose edge-length ratio is at
//!   most 2 (see [`quad_divisions`]). Mesh triangles become `n^2` triangles similar to the input
//!   triangle (`n = ceil(longest edge / patch_size)`), so their shape is the input's shape.
//! - Patch areas are analytic (`|u x v| / (na nb)`, `A / n^2`), so they sum to the surface's area to
//!   rounding.
//! - Vertices are shared by the patches of one side of one planar piece (a quad, a box face) and,
//!   for an OBJ mesh, by the patches of one side of the whole mesh as the file indexes them (tobj
//!   `single_index`, so a vertex with two normals in the file, a crease, is two vertices). Box faces
//!   meeting at an edge do not share vertices: interpolating across a crease would smear a red wall
//!   into the floor. Where two triangles of a mesh are subdivided with different `n`, the finer one
//!   has T-junctions on the common edge.
//! - A two-sided surface becomes two patches per piece, with opposite normals and vertex order and
//!   separate vertices (the two sides have independent radiosities).
//! - Degenerate mesh triangles (area at most `1e-12` times the squared longest edge: repeated or
//!   collinear vertices) are dropped and counted in [`MeshStats::dropped_triangles`].
#![deny(missing_docs)]

mod obj;

use std::collections::HashMap;
use std::path::PathBuf;
use zonal_core::memory::Budget;
use zonal_core::{DVec3, Elements, NO_VERTEX};
use zonal_scene::{BoxFace, BoxSurface, Facing, LoadedScene, ObjSurface, QuadSurface, Sides, Surface};

/// A surface could not be turned into patches.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// An OBJ file could not be read or parsed.
    #[error("{}: {message}", file.display())]
    Obj {
        /// The OBJ file.
        file: PathBuf,
        /// What went wrong, and the fix.
        message: String,
    },
    /// The scene asks for more patches or vertices than the element numbering holds.
    #[error(transparent)]
    Scene(#[from] zonal_scene::SceneError),
}

/// What [`build`] did, for the stage report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshStats {
    /// Mesh triangles dropped as degenerate (zero area, repeated or collinear vertices).
    pub dropped_triangles: u64,
    /// Total area of the surfaces as given (each side counted; dropped triangles excluded), m^2.
    pub surface_area: f64,
    /// Largest edge-length ratio (longest / shortest edge) of any quad patch (1 for squares).
    pub max_quad_aspect: f64,
    /// Per scene surface: name (or `surfaces[i]`), patches made, area given (m^2).
    pub surfaces: Vec<SurfaceStats>,
}

/// Per-surface numbers of [`MeshStats`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceStats {
    /// The surface's name, or `surfaces[i]` when it has none.
    pub name: String,
    /// Patches made from it.
    pub patches: u64,
    /// Its area as given (each side counted), m^2.
    pub area: f64,
    /// Triangles dropped as degenerate.
    pub dropped_triangles: u64,
}

/// The growing patch arrays (the geometric half of [`Elements`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PatchBuilder {
    /// Shared vertices.
    pub vertices: Vec<[f64; 3]>,
    /// Per patch: vertex indices, counter-clockwise seen from the front; `NO_VERTEX` fourth for a triangle.
    pub patch_vertices: Vec<[u32; 4]>,
    /// Per patch: area (m^2).
    pub patch_area: Vec<f64>,
    /// Per patch: unit front normal.
    pub patch_normal: Vec<[f64; 3]>,
    /// Per patch: centroid.
    pub patch_centroid: Vec<[f64; 3]>,
    /// Per patch: scene surface index.
    pub patch_surface: Vec<u32>,
    /// Largest quad edge-length ratio so far.
    pub max_quad_aspect: f64,
}

/// The number of divisions `(na, nb)` of a parallelogram with edge lengths `a` and `b` into patches
/// with edges at most `patch_size`, chosen so that each patch's edge ratio `max(a/na, b/nb) /
/// min(a/na, b/nb)` is at most 2.
///
/// The shorter edge gets `ceil(b / patch_size)` divisions (length `hb`); the longer gets
/// `max(ceil(a / patch_size), round(a / hb))`. With `x = a / hb >= 1`, rounding keeps the ratio in
/// `[2/3, 3/2]`; where the size limit wins instead, `a/na > patch_size / 2 >= hb / 2` when `na >= 2`.
pub fn quad_divisions(a: f64, b: f64, patch_size: f64) -> (u64, u64) {
    let (long, short, swapped) = if a >= b { (a, b, false) } else { (b, a, true) };
    let ns = divisions(short, patch_size);
    let hs = short / ns as f64;
    let nl = divisions(long, patch_size).max(((long / hs).round() as u64).max(1));
    if swapped {
        (ns, nl)
    } else {
        (nl, ns)
    }
}

/// `ceil(len / patch_size)`, at least 1, with a relative slack of 1e-9 so that a length that is a
/// whole number of patch sizes up to rounding (1.0 / 0.1) does not get an extra sliver row.
fn divisions(len: f64, patch_size: f64) -> u64 {
    ((len / patch_size) * (1.0 - 1e-9)).ceil().max(1.0) as u64
}

impl PatchBuilder {
    fn vertex(&mut self, p: DVec3) -> u32 {
        self.vertices.push(p.to_array());
        (self.vertices.len() - 1) as u32
    }

    fn push(&mut self, v: [u32; 4], area: f64, normal: DVec3, surface: u32) {
        let corners: Vec<DVec3> = v.iter().filter(|&&i| i != NO_VERTEX).map(|&i| DVec3::from(self.vertices[i as usize])).collect();
        let c = corners.iter().copied().sum::<DVec3>() / corners.len() as f64;
        self.patch_vertices.push(v);
        self.patch_area.push(area);
        self.patch_normal.push(normal.to_array());
        self.patch_centroid.push(c.to_array());
        self.patch_surface.push(surface);
    }

    /// Number of patches so far.
    pub fn patch_count(&self) -> usize {
        self.patch_area.len()
    }

    /// Subdivides the parallelogram `origin + s u + t v` (s, t in [0, 1]) into patches of edges at
    /// most `patch_size` ([`quad_divisions`]), sharing vertices among them. The front normal is
    /// `u x v`, or `v x u` with `back`. Returns the area of the parallelogram.
    pub fn parallelogram(&mut self, origin: DVec3, u: DVec3, v: DVec3, patch_size: f64, surface: u32, back: bool) -> f64 {
        let (na, nb) = quad_divisions(u.length(), v.length(), patch_size);
        let cross = u.cross(v);
        let area = cross.length();
        let normal = if back { -cross / area } else { cross / area };
        // Shared vertex grid, (na + 1) x (nb + 1), `i` along u fastest.
        let base = self.vertices.len() as u32;
        for j in 0..=nb {
            for i in 0..=na {
                // Corners and edges land exactly on the parallelogram's own corners and edges.
                let p = origin + u * (i as f64 / na as f64) + v * (j as f64 / nb as f64);
                self.vertex(p);
            }
        }
        let grid: Vec<u32> = (0..(na + 1) * (nb + 1)).map(|k| base + k as u32).collect();
        self.grid_quads(&grid, (na, nb), (u, v), area, normal, surface, back);
        area
    }

    /// Pushes the `na x nb` quad patches of a parallelogram with edges `u`, `v` and area `area`
    /// whose vertex ids are `grid` (`(na + 1) x (nb + 1)`, `i` along u fastest).
    #[allow(clippy::too_many_arguments)]
    fn grid_quads(&mut self, grid: &[u32], (na, nb): (u64, u64), (u, v): (DVec3, DVec3), area: f64, normal: DVec3, surface: u32, back: bool) {
        let id = |i: u64, j: u64| grid[(i + j * (na + 1)) as usize];
        let patch_area = area / (na * nb) as f64;
        let (ha, hb) = (u.length() / na as f64, v.length() / nb as f64);
        self.max_quad_aspect = self.max_quad_aspect.max(ha.max(hb) / ha.min(hb));
        for j in 0..nb {
            for i in 0..na {
                let quad = if back {
                    [id(i, j), id(i, j + 1), id(i + 1, j + 1), id(i + 1, j)]
                } else {
                    [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]
                };
                self.push(quad, patch_area, normal, surface);
            }
        }
    }

    /// Subdivides the parallelogram face with world corners `p` (counter-clockwise seen from the
    /// front, `p[0] + p[2] = p[1] + p[3]`) and mesh vertex ids `ids` into a grid of quad patches
    /// ([`quad_divisions`] of its edges `p[1] - p[0]` and `p[3] - p[0]`), sharing its corners and
    /// edge points with neighbouring faces of the same mesh side through `shared`. Returns the
    /// face's area.
    pub fn mesh_parallelogram(&mut self, p: [DVec3; 4], ids: [u32; 4], patch_size: f64, surface: u32, back: bool, shared: &mut SharedVertices) -> f64 {
        let (u, v) = (p[1] - p[0], p[3] - p[0]);
        let (na, nb) = quad_divisions(u.length(), v.length(), patch_size);
        let cross = u.cross(v);
        let area = cross.length();
        let normal = if back { -cross / area } else { cross / area };
        let mut grid = vec![0u32; ((na + 1) * (nb + 1)) as usize];
        for j in 0..=nb {
            for i in 0..=na {
                let id = match (i, j) {
                    (0, 0) => shared.corner(self, ids[0], p[0]),
                    (i, 0) if i == na => shared.corner(self, ids[1], p[1]),
                    (i, j) if i == na && j == nb => shared.corner(self, ids[2], p[2]),
                    (0, j) if j == nb => shared.corner(self, ids[3], p[3]),
                    (i, 0) => shared.edge(self, (ids[0], p[0]), (ids[1], p[1]), i, na),
                    (i, j) if i == na => shared.edge(self, (ids[1], p[1]), (ids[2], p[2]), j, nb),
                    (i, j) if j == nb => shared.edge(self, (ids[3], p[3]), (ids[2], p[2]), i, na),
                    (0, j) => shared.edge(self, (ids[0], p[0]), (ids[3], p[3]), j, nb),
                    (i, j) => self.vertex(p[0] + u * (i as f64 / na as f64) + v * (j as f64 / nb as f64)),
                };
                grid[(i + j * (na + 1)) as usize] = id;
            }
        }
        self.grid_quads(&grid, (na, nb), (u, v), area, normal, surface, back);
        area
    }

    /// Subdivides the triangle with world corners `p` (counter-clockwise seen from the front) and
    /// mesh vertex ids `ids` into `n^2` similar triangles, `n = ceil(longest edge / patch_size)`.
    /// `shared` maps mesh corners and edge points to vertices already made for neighbouring
    /// triangles of the same mesh side. Returns the triangle's area.
    pub fn triangle(&mut self, p: [DVec3; 3], ids: [u32; 3], patch_size: f64, surface: u32, back: bool, shared: &mut SharedVertices) -> f64 {
        let [a, b, c] = p;
        let cross = (b - a).cross(c - a);
        let area = 0.5 * cross.length();
        let longest = (b - a).length().max((c - b).length()).max((a - c).length());
        let n = divisions(longest, patch_size);
        let normal = if back { -cross.normalize() } else { cross.normalize() };
        // Vertex (i, j) is a + i/n (b - a) + j/n (c - a), i + j <= n.
        let mut grid = vec![0u32; ((n + 1) * (n + 2) / 2) as usize];
        let slot = |i: u64, j: u64| (j * (n + 1) - j * (j.saturating_sub(1)) / 2 + i) as usize;
        // Row j holds i = 0..=n-j; its start is sum_{r<j} (n + 1 - r) = j (n + 1) - j (j - 1) / 2.
        for j in 0..=n {
            for i in 0..=(n - j) {
                let id = if i == 0 && j == 0 {
                    shared.corner(self, ids[0], a)
                } else if i == n {
                    shared.corner(self, ids[1], b)
                } else if j == n {
                    shared.corner(self, ids[2], c)
                } else if j == 0 {
                    shared.edge(self, (ids[0], a), (ids[1], b), i, n)
                } else if i == 0 {
                    shared.edge(self, (ids[0], a), (ids[2], c), j, n)
                } else if i + j == n {
                    shared.edge(self, (ids[1], b), (ids[2], c), j, n)
                } else {
                    self.vertex(a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64))
                };
                grid[slot(i, j)] = id;
            }
        }
        let sub_area = area / (n * n) as f64;
        let put = |s: &mut Self, t: [u32; 3]| {
            let t = if back { [t[0], t[2], t[1], NO_VERTEX] } else { [t[0], t[1], t[2], NO_VERTEX] };
            s.push(t, sub_area, normal, surface);
        };
        for j in 0..n {
            for i in 0..(n - j) {
                put(self, [grid[slot(i, j)], grid[slot(i + 1, j)], grid[slot(i, j + 1)]]);
                if i + j + 1 < n {
                    put(self, [grid[slot(i + 1, j)], grid[slot(i + 1, j + 1)], grid[slot(i, j + 1)]]);
                }
            }
        }
        area
    }
}

/// Vertices of one side of one mesh that neighbouring triangles share: the mesh's own vertices and
/// the points that subdivision puts on mesh edges.
#[derive(Clone, Debug, Default)]
pub struct SharedVertices {
    corners: HashMap<u32, u32>,
    edges: HashMap<(u32, u32, u64, u64), u32>,
}

impl SharedVertices {
    fn corner(&mut self, b: &mut PatchBuilder, id: u32, p: DVec3) -> u32 {
        *self.corners.entry(id).or_insert_with(|| b.vertex(p))
    }

    /// Point `k / n` of the way from `x` to `y`, made once per (edge, k, n) and always computed from
    /// the edge's lower-numbered end, so both triangles of an edge get the same vertex.
    fn edge(&mut self, b: &mut PatchBuilder, x: (u32, DVec3), y: (u32, DVec3), k: u64, n: u64) -> u32 {
        let (lo, hi, k) = if x.0 <= y.0 { (x, y, k) } else { (y, x, n - k) };
        *self.edges.entry((lo.0, hi.0, k, n)).or_insert_with(|| b.vertex(lo.1 + (hi.1 - lo.1) * (k as f64 / n as f64)))
    }
}

/// The world-space pieces of a box surface: `(face, origin, u, v)` with `u x v` pointing the way
/// `facing` asks, for every face not omitted.
pub fn box_faces(min: [f64; 3], max: [f64; 3], facing: Facing, omit: &[BoxFace]) -> Vec<(BoxFace, DVec3, DVec3, DVec3)> {
    let (lo, hi) = (DVec3::from(min), DVec3::from(max));
    let d = hi - lo;
    let (dx, dy, dz) = (DVec3::new(d.x, 0.0, 0.0), DVec3::new(0.0, d.y, 0.0), DVec3::new(0.0, 0.0, d.z));
    // Outward orientation: u x v is the outward normal.
    let faces = [
        (BoxFace::NegX, lo, dz, dy),
        (BoxFace::PosX, DVec3::new(hi.x, lo.y, lo.z), dy, dz),
        (BoxFace::NegY, lo, dx, dz),
        (BoxFace::PosY, DVec3::new(lo.x, hi.y, lo.z), dz, dx),
        (BoxFace::NegZ, lo, dy, dx),
        (BoxFace::PosZ, DVec3::new(lo.x, lo.y, hi.z), dx, dy),
    ];
    faces
        .into_iter()
        .filter(|(f, ..)| !omit.contains(f))
        .map(|(f, o, u, v)| match facing {
            Facing::Outward => (f, o, u, v),
            Facing::Inward => (f, o, v, u),
        })
        .collect()
}

/// Reads an OBJ file as [`build`] does and returns its kept faces (triangles and parallelogram
/// quads) and dropped (degenerate) face counts (for inspection and the fuzzer).
pub fn read_obj(path: &std::path::Path, placement: &zonal_scene::Placement) -> Result<(usize, u64), MeshError> {
    obj::load(path, placement).map(|m| (m.triangles.len() + m.quads.len(), m.dropped))
}

/// Builds the patches of every surface of `scene` into `e` (vertices, patch arrays, per-band
/// reflectance and emission from the surface's material). Zones are left untouched.
///
/// Before it meshes a surface it predicts that surface's patches and refuses, with the predicted
/// size, when all patches so far would exceed `budget` ([`bytes_per_patch`] each): no scene makes
/// it abort on a failed allocation.
pub fn build(scene: &LoadedScene, e: &mut Elements, budget: &Budget) -> Result<MeshStats, MeshError> {
    let s = &scene.scene;
    let nb = scene.band_count();
    let mut b = PatchBuilder::default();
    let mut stats = MeshStats::default();
    let per_patch = bytes_per_patch(nb);
    let mut predicted = 0u64;
    for (si, surf) in s.surfaces.iter().enumerate() {
        // The surface's own patch size, or the scene's; a refusal names the one that was used.
        let (patch_size, size_field) = match surf.patch_size() {
            Some(h) => (h, format!("surfaces[{si}].patch_size")),
            None => (s.discretisation.patch_size, "discretisation.patch_size".to_string()),
        };
        let sides_n = match surf.sides() {
            Sides::One => 1u64,
            Sides::Two => 2,
        };
        let mut obj_mesh = None;
        let count: u64 = match surf {
            Surface::Quad(QuadSurface { edge_u, edge_v, .. }) => {
                let (na, nb) = quad_divisions(DVec3::from(*edge_u).length(), DVec3::from(*edge_v).length(), patch_size);
                na.saturating_mul(nb)
            }
            Surface::Box(BoxSurface { min, max, facing, omit, .. }) => box_faces(*min, *max, *facing, omit)
                .iter()
                .map(|(_, _, u, v)| {
                    let (na, nb) = quad_divisions(u.length(), v.length(), patch_size);
                    na.saturating_mul(nb)
                })
                .fold(0u64, u64::saturating_add),
            Surface::Obj(ObjSurface { file, placement, .. }) => {
                let mesh = obj::load(&scene.resolve(file), placement)?;
                let c = mesh
                    .triangles
                    .iter()
                    .map(|t| {
                        let [a, b2, c] = t.p;
                        let n = divisions((b2 - a).length().max((c - b2).length()).max((a - c).length()), patch_size);
                        n.saturating_mul(n)
                    })
                    .chain(mesh.quads.iter().map(|q| {
                        let (na, nb) = quad_divisions((q.p[1] - q.p[0]).length(), (q.p[3] - q.p[0]).length(), patch_size);
                        na.saturating_mul(nb)
                    }))
                    .fold(0u64, u64::saturating_add);
                obj_mesh = Some(mesh);
                c
            }
        };
        predicted = predicted.saturating_add(count.saturating_mul(sides_n));
        let label = surface_label(surf, si);
        let limit = (u32::MAX - 1) as u64;
        if predicted >= limit {
            return Err(MeshError::Scene(zonal_scene::SceneError::new(&scene.path, &size_field, format!("the surfaces up to {label} make {predicted} patches, more than the element numbering holds ({limit}): make patch_size larger"))));
        }
        if let Err(over) = budget.check(predicted.saturating_mul(per_patch), format!("{predicted} patches (the surfaces up to {label}, {per_patch} B each)")) {
            return Err(MeshError::Scene(zonal_scene::SceneError::new(&scene.path, &size_field, format!("{over}: make patch_size larger (patches grow as patch_size^-2)"))));
        }
        let before = b.patch_count();
        let sides: &[bool] = match surf.sides() {
            Sides::One => &[false],
            Sides::Two => &[false, true],
        };
        let mut area = 0.0;
        let mut dropped = 0;
        let name = match surf {
            Surface::Quad(QuadSurface { name, .. }) | Surface::Box(BoxSurface { name, .. }) | Surface::Obj(ObjSurface { name, .. }) => name.clone(),
        };
        match surf {
            Surface::Quad(QuadSurface { origin, edge_u, edge_v, .. }) => {
                for &back in sides {
                    area += b.parallelogram(DVec3::from(*origin), DVec3::from(*edge_u), DVec3::from(*edge_v), patch_size, si as u32, back);
                }
            }
            Surface::Box(BoxSurface { min, max, facing, omit, .. }) => {
                for (_, o, u, v) in box_faces(*min, *max, *facing, omit) {
                    for &back in sides {
                        area += b.parallelogram(o, u, v, patch_size, si as u32, back);
                    }
                }
            }
            Surface::Obj(_) => {
                let mesh = obj_mesh.take().expect("loaded above for the prediction");
                for &back in sides {
                    let mut shared = SharedVertices::default();
                    for t in &mesh.triangles {
                        area += b.triangle(t.p, t.ids, patch_size, si as u32, back, &mut shared);
                    }
                    for q in &mesh.quads {
                        area += b.mesh_parallelogram(q.p, q.ids, patch_size, si as u32, back, &mut shared);
                    }
                }
                dropped = mesh.dropped;
            }
        }
        if b.vertices.len() >= NO_VERTEX as usize || b.patch_count() >= u32::MAX as usize {
            return Err(MeshError::Scene(zonal_scene::SceneError::new(
                &scene.path,
                "discretisation.patch_size",
                format!("the surfaces make more than {} patches or vertices: make patch_size larger", u32::MAX - 1),
            )));
        }
        stats.dropped_triangles += dropped;
        stats.surface_area += area;
        stats.surfaces.push(SurfaceStats {
            name: name.unwrap_or_else(|| format!("surfaces[{si}]")),
            patches: (b.patch_count() - before) as u64,
            area,
            dropped_triangles: dropped,
        });
    }
    stats.max_quad_aspect = b.max_quad_aspect;
    // Materials, per patch and band (validation guarantees every material exists).
    let mut refl = Vec::with_capacity(b.patch_count() * nb);
    let mut emis = Vec::with_capacity(b.patch_count() * nb);
    for &si in &b.patch_surface {
        let m = &s.materials[s.surfaces[si as usize].material()];
        for band in 0..nb {
            refl.push(m.reflectance.get(band));
            emis.push(m.emission.get(band));
        }
    }
    e.vertices = b.vertices;
    e.patch_vertices = b.patch_vertices;
    e.patch_area = b.patch_area;
    e.patch_normal = b.patch_normal;
    e.patch_centroid = b.patch_centroid;
    e.patch_surface = b.patch_surface;
    e.patch_reflectance = refl;
    e.patch_emission = emis;
    Ok(stats)
}

/// The memory a patch costs while the elements are built and written: its vertex (about one per
/// patch), corner indices, area, normal, centroid, surface, reflectance and emission per band,
/// twice (vectors grow by doubling).
pub fn bytes_per_patch(bands: usize) -> u64 {
    2 * (24 + 16 + 8 + 24 + 24 + 4 + 16 * bands as u64)
}

fn surface_label(surf: &Surface, si: usize) -> String {
    match surf {
        Surface::Quad(QuadSurface { name, .. }) | Surface::Box(BoxSurface { name, .. }) | Surface::Obj(ObjSurface { name, .. }) => match name {
            Some(n) => format!("surfaces[{si}] ({n:?})"),
            None => format!("surfaces[{si}]"),
        },
    }
}

/// Vertex-to-patch adjacency in compressed rows: the patches touching vertex `v` are
/// `patches[offsets[v] .. offsets[v + 1]]`, in increasing order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VertexPatches {
    /// Row starts, one per vertex plus one.
    pub offsets: Vec<u32>,
    /// Patch indices.
    pub patches: Vec<u32>,
}

impl VertexPatches {
    /// The patches touching vertex `v`.
    pub fn of(&self, v: u32) -> &[u32] {
        &self.patches[self.offsets[v as usize] as usize..self.offsets[v as usize + 1] as usize]
    }
}

/// The adjacency the renderer needs to interpolate radiosity at vertices (for example the
/// area-weighted mean of the patches around each vertex).
pub fn vertex_patches(patch_vertices: &[[u32; 4]], vertex_count: usize) -> VertexPatches {
    let mut counts = vec![0u32; vertex_count + 1];
    for pv in patch_vertices {
        for &v in pv.iter().filter(|&&v| v != NO_VERTEX) {
            counts[v as usize + 1] += 1;
        }
    }
    for i in 0..vertex_count {
        counts[i + 1] += counts[i];
    }
    let mut fill = counts.clone();
    let mut patches = vec![0u32; counts[vertex_count] as usize];
    for (p, pv) in patch_vertices.iter().enumerate() {
        for &v in pv.iter().filter(|&&v| v != NO_VERTEX) {
            patches[fill[v as usize] as usize] = p as u32;
            fill[v as usize] += 1;
        }
    }
    VertexPatches { offsets: counts, patches }
}

#[cfg(test)]
mod tests;
