//! Hierarchical factors (`discretisation.formfactors.exchange`, docs/model.md section 9): the
//! choice of `auto`, the run, the merge of hierarchical shards, and their report fields.

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use zonal_core::memory::{human, Budget};
use zonal_format::factors::{Factors, FactorsInfo, HierData, HierInfo};
use zonal_format::report::Report;
use zonal_format::reports::{FactorsSummary, FormFactorsReport, HierarchyReport};
use zonal_format::{Hasher, InputHash, Kind};
use zonal_formfactor::hierarchy::{self, HierRows, Hierarchy};
use zonal_formfactor::{Method, Settings};
use zonal_scene::ExchangeStorage;

use crate::{RunArgs, SHARD_SUFFIX, TOOL};

/// `auto` keeps dense factors up to this size (all matrices): below it a dense solve is as fast
/// and exact per pair.
pub const AUTO_DENSE_BYTES: u64 = 1 << 30;

/// Bytes per block while estimating: the pair, two incidence entries, the atomic sums and the
/// finished sums of every matrix.
fn bytes_per_block(m: usize) -> u64 {
    8 + 16 + 16 * m as u64
}

/// What `exchange` resolves to for these elements: `Dense` or `Hierarchical`, and why.
pub fn choose(s: &Settings, e: &zonal_core::Elements, budget: &Budget) -> (ExchangeStorage, String) {
    choose_by(s.exchange, s.method, zonal_formfactor::predicted_bytes(e, &(0..e.element_count())), budget.bytes)
}

/// [`choose`] from the numbers: `auto` keeps dense factors of `dense` bytes when they take at most
/// [`AUTO_DENSE_BYTES`] and fit the budget (and always for the hemi-cube, which fills dense rows).
pub fn choose_by(exchange: ExchangeStorage, method: Method, dense: u64, budget: u64) -> (ExchangeStorage, String) {
    match exchange {
        ExchangeStorage::Auto if method == Method::Rays && (dense > AUTO_DENSE_BYTES || dense > budget) => (
            ExchangeStorage::Hierarchical,
            format!("exchange auto: dense factors would take {} (over {} or the memory budget {})", human(dense), human(AUTO_DENSE_BYTES), human(budget)),
        ),
        ExchangeStorage::Auto => (ExchangeStorage::Dense, format!("exchange auto: dense factors take {}", human(dense))),
        other => (other, format!("exchange {}", other.name())),
    }
}


fn hash(geometry_hash: &str, s: &Settings, rows: std::ops::Range<usize>) -> InputHash {
    // v2: emitting patches get clusters of their own (the tree changed).
    let mut h = Hasher::new("zonal-formfactors hierarchical v4");
    h.str(geometry_hash).u64(s.rays_per_element as u64).u64(s.seed).f64s(&[s.link_ratio, s.link_tolerance, s.cluster_cone_deg]);
    h.u64(rows.start as u64).u64(rows.end as u64);
    h.finish()
}

fn settings_json(s: &Settings) -> serde_json::Value {
    serde_json::json!({ "method": "rays", "exchange": "hierarchical", "rays_per_element": s.rays_per_element, "seed": s.seed, "link_ratio": s.link_ratio, "link_tolerance": s.link_tolerance, "cluster_cone_deg": s.cluster_cone_deg })
}

fn settings_from_json(v: &serde_json::Value) -> Option<Settings> {
    let s = Settings {
        method: Method::Rays,
        exchange: ExchangeStorage::Hierarchical,
        rays_per_element: u32::try_from(v.get("rays_per_element")?.as_u64()?).ok()?,
        seed: v.get("seed")?.as_u64()?,
        link_ratio: v.get("link_ratio")?.as_f64()?,
        link_tolerance: v.get("link_tolerance")?.as_f64()?,
        cluster_cone_deg: v.get("cluster_cone_deg")?.as_f64()?,
        ..Settings::default()
    };
    (settings_json(&s) == *v).then_some(s)
}

/// Builds the hierarchy within the memory budget, or refuses with the ways out.
fn build(scene_path: &Path, e: &zonal_core::Elements, s: &Settings, budget: &Budget) -> Result<Hierarchy> {
    let n = e.element_count() as u64;
    let m = zonal_formfactor::band_matrices(e).1.len();
    // The tree (two nodes per element with their boxes) and a row scratch per thread.
    let fixed = zonal_core::memory::product(&[n, 2, 96]).saturating_add(zonal_core::memory::product(&[n, m as u64, 8, std::thread::available_parallelism().map_or(1, |t| t.get()) as u64]));
    if let Err(over) = budget.check(fixed, format!("the cluster tree over {n} elements")) {
        bail!("{}: {over}: make discretisation.patch_size or zone_size larger, or raise {}", scene_path.display(), zonal_cli::MEMORY_LIMIT_VAR);
    }
    let max_blocks = ((budget.bytes - fixed) / bytes_per_block(m)).min((1u64 << 31) - 1) as usize;
    hierarchy::build(e, s, max_blocks).map_err(|err| match err {
        zonal_formfactor::Error::TooManyBlocks { limit } => anyhow!(
            "{}: {} patches and {} zones: the hierarchy needs more than {limit} blocks ({} at {} B each, the memory budget {}): raise discretisation.formfactors.link_ratio (now {}; larger links, fewer blocks), make patch_size or zone_size larger, or raise {}",
            scene_path.display(),
            e.patch_count(),
            e.zone_count(),
            human(limit as u64 * bytes_per_block(m)),
            bytes_per_block(m),
            human(budget.bytes),
            s.link_ratio,
            zonal_cli::MEMORY_LIMIT_VAR
        ),
        other => anyhow!("{}: {other}", scene_path.display()),
    })
}

/// The hierarchical run of `zonal-formfactors` (after `choose` picked it).
#[allow(clippy::too_many_arguments)] // the pieces run() has already loaded
pub fn run(a: &RunArgs, scene: &zonal_scene::LoadedScene, ef: &zonal_format::elements::ElementsFile, s: &Settings, rows: std::ops::Range<usize>, why: &str, out: &Path, budget: &Budget, t0: std::time::Instant) -> Result<()> {
    let e = &ef.elements;
    let n = e.element_count();
    let shard = rows != (0..n);
    let h = hash(&ef.info.geometry_hash, s, rows.clone());
    if a.check {
        return crate::print_check(out, &h, a.force, n);
    }
    let _lock = zonal_format::lock::OutputLock::acquire(out, TOOL)?;
    if zonal_cli::skip_if_current(TOOL, out, Kind::Factors, &h, a.force, &[])? {
        return Ok(());
    }
    let tb = std::time::Instant::now();
    let hier = build(&scene.path, e, s, budget)?;
    let build_seconds = tb.elapsed().as_secs_f64();
    // Before the sums are allocated: blocks (pairs, incidence, two sums per matrix) and the
    // far blocks' members (two sums per matrix while estimating, then one share).
    let m = zonal_formfactor::band_matrices(e).1.len() as u64;
    let entries = zonal_core::hierarchy::Members::entries_for(&hier.tree, &hier.blocks, hier.share_depth);
    let need = zonal_core::memory::product(&[hier.blocks.len() as u64, bytes_per_block(m as usize)]).saturating_add(zonal_core::memory::product(&[entries, 24, m]));
    if let Err(over) = budget.check(need, format!("the hierarchy's {} blocks and {entries} far-block members", hier.blocks.len())) {
        bail!("{}: {} patches and {} zones: {over}: raise discretisation.formfactors.link_ratio (now {}) or link_tolerance (now {}) for fewer, larger blocks, make zone_size or patch_size larger, or raise {}", scene.path.display(), e.patch_count(), e.zone_count(), s.link_ratio, s.link_tolerance, zonal_cli::MEMORY_LIMIT_VAR);
    }
    let dense = zonal_formfactor::predicted_bytes(e, &(0..n));
    log::info!("{}: {n} elements, {} blocks ({} near), depth {}, built in {build_seconds:.2} s ({why})", scene.path.display(), hier.blocks.len(), hier.near_blocks, hier.depth);
    let pb = zonal_cli::progress(rows.len() as u64, "factors", a.quiet);
    let (f, stats, layout) = hierarchy::estimate(e, s, &hier, rows.clone(), &|k| pb.inc(k));
    pb.finish_and_clear();
    if f.unplaced > 0 {
        bail!("{}: {} deposits found no block: the hierarchy is not a partition of the pairs (a bug; please report it with the scene)", scene.path.display(), f.unplaced);
    }
    let mut report = Report::new(TOOL);
    // A shard stores sums, not shares: no use for the layout.
    let layout = (!shard).then_some(layout);
    let est = Estimate { stats, rows: rows.clone(), build_seconds, merged_shards: None, layout };
    zonal_cli::say_ineffective(&mut report, &scene.path, zonal_scene::ineffective::for_formfactors(&scene.scene, Method::Rays));
    if e.zone_count() == 0 {
        report.left_out("volume factors (SiVk, VkVm)", "the scene has no medium");
    }
    if f.matrices == 1 && e.band_count() > 1 {
        report.left_out("one matrix per band", "the media are grey (or absent): one matrix serves every band");
    }
    report.left_out(format!("dense N x N factors ({})", human(dense)), format!("{why}: {n} elements are stored as blocks of clusters (docs/model.md section 9)"));
    finish(out, &ef.info.geometry_hash, h, &e.bands, hier, f, s, shard, dense, report, est, t0)
}

/// What the report says of the estimate (or the merge).
struct Estimate {
    stats: zonal_formfactor::Stats,
    rows: std::ops::Range<usize>,
    build_seconds: f64,
    merged_shards: Option<u64>,
    /// The estimate's member layout, for the shares (`None`: built there).
    layout: Option<zonal_core::hierarchy::Members>,
}

/// Writes the file (a complete one without its empty blocks) and the report.
#[allow(clippy::too_many_arguments)] // one argument per piece of the file and its report
fn finish(out: &Path, geometry_hash: &str, hash: InputHash, bands: &[String], mut hier: Hierarchy, mut f: HierRows, s: &Settings, shard: bool, dense: u64, mut report: Report, mut est: Estimate, t0: std::time::Instant) -> Result<()> {
    let m = f.matrices;
    let all_blocks = hier.blocks.len();
    // What the file stores per block and per far-block member: a shard its integer sums, a
    // complete file the combined G per block [M, L] and the members' shares [M, E].
    let n = f.patches + f.zones;
    let (values, members, defect) = if shard {
        (std::mem::take(&mut f.sums), std::mem::take(&mut f.members), None)
    } else {
        // Blocks that received nothing (parts of one plane, pairs that see nothing) are dropped.
        let l = hier.blocks.len();
        let g: Vec<Vec<f64>> = (0..m).map(|mi| hierarchy::block_g(&f, &hier.tree, &hier.blocks, mi)).collect();
        let keep: Vec<bool> = (0..l).map(|k| g.iter().any(|gm| gm[k] != 0.0)).collect();
        let kept = keep.iter().filter(|&&k| k).count();
        let mut values = Vec::with_capacity(m * kept);
        for gm in &g {
            values.extend((0..l).filter(|&k| keep[k]).map(|k| gm[k]));
        }
        // The shares of the far blocks, in place of their sums; then those of the blocks kept.
        // (The estimate's member layout serves both: another costs seconds at 10^5 elements.)
        let layout = est.layout.take().unwrap_or_else(|| zonal_core::hierarchy::Members::new(&hier.tree, &hier.blocks, hier.share_depth));
        let old = hierarchy::shares_in_place(&mut f, &hier.tree, &hier.blocks, layout);
        // The sharing's defect on every block, before the empty ones are dropped: they have
        // G = 0 in every matrix and add nothing to a row (the same sums, on the layout at hand).
        let defect = sharing_defect(&hier, &old, &g, &f.members, &f.weight, &f.escape, m, n);
        let all_far_kept = (0..l).all(|k| keep[k] || old.offset[k] == u64::MAX);
        let shares = if all_far_kept {
            std::mem::take(&mut f.members)
        } else {
            let ne = old.entries();
            let mut kept_shares = vec![];
            for mi in 0..m {
                for k in (0..l).filter(|&k| keep[k]) {
                    for side in 0..2 {
                        if let Some(r) = old.side_of(k, side, hier.blocks[k]) {
                            kept_shares.extend_from_slice(&f.members[mi * ne + r.start..mi * ne + r.end]);
                        }
                    }
                }
            }
            kept_shares
        };
        drop(old);
        f.members = vec![];
        let mut it = keep.iter();
        hier.blocks.retain(|_| *it.next().unwrap_or(&false));
        report.left_out(format!("{} blocks that exchange nothing", l - kept), "no ray joined their clusters (parts of one plane, or hidden from each other)");
        (values, shares, Some(defect))
    };
    let l = hier.blocks.len();
    let per_block = if shard { 8 + 16 * m } else { 8 + 8 * m };
    let entries = members.len() / (m.max(1) * if shard { 2 } else { 1 });
    let bytes = (hier.tree.len() * 12 + l * per_block + 16 * m * f.rows.len() + members.len() * 8) as u64;
    let (max, mean, rms) = defect.unwrap_or((0.0, 0.0, 0.0));
    let st = &est.stats;
    report.fields(&FormFactorsReport {
        method: "rays".into(),
        rays_per_element: Some(s.rays_per_element as u64),
        seed: Some(s.seed),
        hemicube_resolution: None,
        hemicube_cells_per_patch: None,
        cube_cells_per_zone: None,
        rays: st.rays,
        grid_steps: st.grid_steps,
        rays_per_second: if st.seconds > 0.0 { st.rays as f64 / st.seconds } else { 0.0 },
        estimate_seconds: st.seconds,
        standard_error_estimate: st.standard_error,
        row_start: est.rows.start as u64,
        row_end: est.rows.end as u64,
        shard,
        smoothing: None,
        factors: FactorsSummary { row_sum_defect_max: max, row_sum_defect_mean: mean, matrices: m as u64, patches: f.patches as u64, zones: f.zones as u64 },
        hierarchy: Some(HierarchyReport {
            exchange: "hierarchical".into(),
            link_ratio: s.link_ratio,
            link_tolerance: s.link_tolerance,
            cluster_cone_deg: s.cluster_cone_deg,
            nodes: hier.tree.len() as u64,
            depth: hier.depth as u64,
            blocks: l as u64,
            blocks_built: all_blocks as u64,
            near_blocks: hier.near_blocks as u64,
            blocks_per_element: l as f64 / n.max(1) as f64,
            member_entries: entries as u64,
            member_entries_per_element: entries as f64 / n.max(1) as f64,
            factors_bytes: bytes,
            dense_bytes: dense,
            hierarchy_build_seconds: est.build_seconds,
            row_sum_defect_rms: defect.map(|_| rms),
            merged_shards: est.merged_shards,
        }),
    });
    let info = FactorsInfo {
        method: if shard { format!("rays{SHARD_SUFFIX}") } else { "rays".into() },
        patches: f.patches as u64,
        zones: f.zones as u64,
        matrices: m as u64,
        band_matrix: f.band_matrix.clone(),
        row_start: f.rows.start as u64,
        row_end: f.rows.end as u64,
        elements_geometry_hash: geometry_hash.to_string(),
    };
    let hi = HierInfo { nodes: hier.tree.len() as u64, blocks: l as u64, members: entries as u64, unit: f.unit.clone(), link_ratio: s.link_ratio, link_tolerance: s.link_tolerance, cluster_cone_deg: s.cluster_cone_deg, share_depth: hier.share_depth };
    let data = HierData { tree_child: hier.tree.child.as_flattened(), tree_element: &hier.tree.element, blocks: hier.blocks.as_flattened(), values: &values, complete: !shard, members: &members };
    zonal_format::factors::write_hierarchical(out, &zonal_cli::writer(TOOL), hash, bands, &info, Some(&settings_json(s)), &hi, data, &f.weight, &f.escape)?;
    let seconds = t0.elapsed().as_secs_f64();
    report.write(out, seconds).with_context(|| format!("{}: cannot write the report", out.display()))?;
    log::info!("{}: hierarchical, rows {}..{} of {} patches + {} zones, {l} blocks ({:.1} per element), {} instead of {} dense, {seconds:.2} s", out.display(), f.rows.start, f.rows.end, f.patches, f.zones, l as f64 / n.max(1) as f64, human(bytes), human(dense));
    Ok(())
}

/// The estimated error of sharing the blocks (complete files): over rows with weight > 0, how far
/// `sum_j G_ij + escape_i` is from `weight_i` (0 for dense rows of the same rays), as
/// `(max, mean, rms)` of the relative defect over every matrix. `g` per matrix and block,
/// `shares` [M, E] in the parts of `layout`.
#[allow(clippy::too_many_arguments)] // the blocks, their values and the rows' weights
fn sharing_defect(hier: &Hierarchy, layout: &zonal_core::hierarchy::Members, g: &[Vec<f64>], shares: &[f64], weight: &[f64], escape: &[f64], m: usize, n: usize) -> (f64, f64, f64) {
    let ne = shares.len() / m.max(1);
    let (mut sq, mut sum, mut count, mut max) = (0.0, 0.0, 0usize, 0.0f64);
    for mi in 0..m {
        let Ok(rs) = zonal_core::hierarchy::row_sums(&hier.tree, &hier.blocks, &g[mi], &shares[mi * ne..(mi + 1) * ne], &weight[mi * n..(mi + 1) * n], layout) else { return (f64::NAN, f64::NAN, f64::NAN) };
        for i in 0..n {
            let wi = weight[mi * n + i];
            if wi > 0.0 {
                let d = ((rs[i] + escape[mi * n + i] - wi) / wi).abs();
                sq += d * d;
                sum += d;
                count += 1;
                max = max.max(d);
            }
        }
    }
    let c = count.max(1) as f64;
    (max, sum / c, (sq / c).sqrt())
}

/// The tree and blocks of an opened hierarchical file, checked.
pub fn read_hierarchy(path: &Path, fa: &Factors) -> Result<Hierarchy> {
    let h = fa.hier_tree().ok_or_else(|| anyhow!("{}: not a hierarchical factors file", path.display()))?;
    let h = h.map_err(|w| anyhow!("{}: the cluster tree is corrupt: {w}; re-run zonal-formfactors", path.display()))?;
    Ok(Hierarchy { tree: h.tree, blocks: h.blocks, near_blocks: 0, depth: 0, share_depth: h.share_depth })
}

/// `zonal-formfactors merge` of hierarchical shards.
pub fn merge(out: &Path, shards: &[PathBuf], t0: std::time::Instant) -> Result<()> {
    let mut parts = vec![];
    let mut first: Option<(FactorsInfo, Vec<String>, serde_json::Value, Hierarchy)> = None;
    for p in shards {
        let fa = Factors::open(p, None)?;
        let info = fa.info.clone();
        if !info.method.ends_with(SHARD_SUFFIX) || !fa.is_hierarchical() {
            bail!("{}: not a hierarchical shard (method {:?}); merge joins files made with --rows from one scene", p.display(), info.method);
        }
        let bands = fa.artifact.meta().bands.clone();
        let settings = fa.settings().cloned().unwrap_or(serde_json::Value::Null);
        let hier = read_hierarchy(p, &fa)?;
        let hi = fa.hierarchy.clone().ok_or_else(|| anyhow!("{}: no hierarchy", p.display()))?;
        if let Some((f0, b0, s0, h0)) = &first {
            if f0.elements_geometry_hash != info.elements_geometry_hash || *b0 != bands || *s0 != settings || h0.tree != hier.tree || h0.blocks != hier.blocks {
                bail!("{}: made from other elements, bands, settings or blocks than {}; recompute the shards from one ELEMENTS file and one scene", p.display(), shards[0].display());
            }
        }
        let m = info.matrices as usize;
        let sums: Vec<f64> = (0..m).flat_map(|k| fa.hier_data(k).map(|d| d.values.to_vec()).unwrap_or_default()).collect();
        parts.push(HierRows {
            patches: info.patches as usize,
            zones: info.zones as usize,
            matrices: m,
            band_matrix: info.band_matrix.clone(),
            rows: info.row_start as usize..info.row_end as usize,
            sums,
            unit: hi.unit.clone(),
            members: (0..m).flat_map(|k| fa.hier_data(k).map(|d| d.members.to_vec()).unwrap_or_default()).collect(),
            weight: (0..m).flat_map(|k| fa.weight(k).to_vec()).collect(),
            escape: (0..m).flat_map(|k| fa.escape(k).to_vec()).collect(),
            unplaced: 0,
        });
        if first.is_none() {
            first = Some((info, bands, settings, hier));
        }
    }
    let (info0, bands, settings, hier) = first.ok_or_else(|| anyhow!("merge: give at least one shard"))?;
    let f = hierarchy::merge(parts)?;
    let s = settings_from_json(&settings).ok_or_else(|| anyhow!("{}: the shard records no hierarchical settings this zonal-formfactors wrote (info.settings {settings})", shards[0].display()))?;
    let report = Report::new(TOOL);
    let n = f.rows.end;
    let est = Estimate { stats: zonal_formfactor::Stats::default(), rows: 0..n, build_seconds: 0.0, merged_shards: Some(shards.len() as u64), layout: None };
    let h = hash(&info0.elements_geometry_hash, &s, 0..n);
    // The dense size for the report, from the counts alone.
    let dense = zonal_core::memory::product(&[f.matrices as u64, n as u64, n as u64, 4]);
    finish(out, &info0.elements_geometry_hash, h, &bands, hier, f, &s, false, dense, report, est, t0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_keeps_dense_where_it_fits() {
        let (gb, small) = (1u64 << 30, 400u64 << 20);
        assert_eq!(choose_by(ExchangeStorage::Auto, Method::Rays, small, 8 * gb).0, ExchangeStorage::Dense);
        assert_eq!(choose_by(ExchangeStorage::Auto, Method::Rays, 2 * gb, 64 * gb).0, ExchangeStorage::Hierarchical);
        assert_eq!(choose_by(ExchangeStorage::Auto, Method::Rays, small, small / 2).0, ExchangeStorage::Hierarchical);
        assert_eq!(choose_by(ExchangeStorage::Auto, Method::Hemicube, 2 * gb, gb).0, ExchangeStorage::Dense);
        assert_eq!(choose_by(ExchangeStorage::Dense, Method::Rays, 2 * gb, gb).0, ExchangeStorage::Dense);
        assert_eq!(choose_by(ExchangeStorage::Hierarchical, Method::Rays, 1, gb).0, ExchangeStorage::Hierarchical);
        assert!(choose_by(ExchangeStorage::Auto, Method::Rays, 2 * gb, 64 * gb).1.contains("2.15 GB"));
    }
}
