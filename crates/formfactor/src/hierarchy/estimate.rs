//! The estimate: every row's rays deposited into its blocks, summed as integers into the
//! shared tallies ([`estimate`]), and the merge of row shards ([`merge`]).

use super::*;

/// Integer sums that the workers add to atomically, zero to begin with. Their memory is asked to
/// be backed by huge pages: the part entries are gigabytes (1.7 GB at 72,000 elements) reached
/// at scattered places, and with huge pages the estimate took 11 % less time at 10,000 elements
/// (measured when every row still added its landings itself).
pub(super) struct Counters(pub(super) Vec<u64>);

// The atomics are the integers' own memory.
const _: () = assert!(std::mem::size_of::<AtomicU64>() == 8 && std::mem::align_of::<AtomicU64>() == std::mem::align_of::<u64>());

impl Counters {
    pub(super) fn new(len: usize) -> Counters {
        let v = vec![0u64; len];
        #[cfg(target_os = "linux")]
        {
            const HUGE: usize = 2 << 20;
            let (start, end) = (v.as_ptr() as usize, v.as_ptr() as usize + len * 8);
            let (lo, hi) = (start.div_ceil(HUGE) * HUGE, end / HUGE * HUGE);
            if hi > lo {
                // SAFETY: the range lies inside the vector's allocation; the advice changes how
                // the kernel backs the pages, not their contents. It is a hint: its failure
                // leaves small pages.
                unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
            }
        }
        Counters(v)
    }
    pub(super) fn cells(&mut self) -> &[AtomicU64] {
        // SAFETY: AtomicU64 has the size and alignment of u64 (asserted above); the integers are
        // borrowed exclusively for the slice's life, so they are reached only as atomics.
        unsafe { std::slice::from_raw_parts(self.0.as_mut_ptr().cast::<AtomicU64>(), self.0.len()) }
    }
    /// The sums as f64 (exact below 2^53), in place.
    pub(super) fn into_values(self) -> Vec<f64> {
        self.0.into_iter().map(|x| x as f64).collect()
    }
}

/// The units of each matrix's sums: its elements' total weight / 2^52.
pub fn units(e: &Elements, kts: &[Vec<f64>]) -> Vec<f64> {
    let area: f64 = e.patch_area.iter().sum();
    kts.iter()
        .map(|kt| {
            let total = area + kt.iter().zip(&e.zone_volume).map(|(k, v)| 4.0 * k * v).sum::<f64>();
            if total > 0.0 {
                total / UNITS
            } else {
                1.0
            }
        })
        .collect()
}

/// Estimates rows `rows` into the blocks of `h` (see the module documentation). `progress` is
/// called with the number of rows finished since its last call. Returns the member layout it
/// summed the parts by, for [`shares_in_place`] (instead of a second one: seconds at 10^5
/// elements).
pub fn estimate(e: &Elements, st: &Settings, h: &Hierarchy, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync)) -> (HierRows, Stats, Members) {
    estimate_with(e, st, h, rows, progress, true)
}

/// [`estimate`], crossing spans of uniform medium in one step only when `spans`.
pub(super) fn estimate_with(e: &Elements, st: &Settings, h: &Hierarchy, rows: Range<usize>, progress: &(dyn Fn(u64) + Sync), spans: bool) -> (HierRows, Stats, Members) {
    let t0 = std::time::Instant::now();
    let (t, band_matrix) = Transport::new(e);
    let (m, n) = (t.m, t.n);
    let l = h.blocks.len();
    let unit = units(e, &crate::band_matrices(e).1);
    let inc = Incidence::new(h.tree.len(), &h.blocks);
    let mut sums_tally = Counters::new(m * l * 2);
    let sums = sums_tally.cells();
    let unplaced = AtomicU64::new(0);
    let tree = &h.tree;
    let mem = MemberIndex::new(tree, &h.blocks, h.share_depth);
    let ne = mem.entries();
    let uniform = if spans { UniformNodes::new(e, tree, &t.kt, m) } else { None };
    let mut members_tally = Counters::new(m * ne * 2);
    let members = members_tally.cells();
    let shared = EstimateSums { sums, members, blocks: l, entries: ne };
    let hot = hot_nodes(tree, &mem);
    struct Work {
        s: Scratch,
        rb: RowBlocks,
        /// The ancestors of the row (root first), a buffer.
        chain: Vec<u32>,
        out: Vec<(usize, RowOut)>,
    }
    // Per row: weights, escapes (per matrix), rays, grid steps, variance sum.
    type RowOut = (Vec<f64>, Vec<f64>, u64, u64, f64);
    // Rows in leaf order, so that a worker's next row shares most of its ancestors: its blocks
    // then change only below the common ancestor (each node's blocks enter a worker's chain
    // about once, not once per row under it).
    let mut seq: Vec<usize> = rows.clone().collect();
    seq.sort_by_key(|&i| mem.rank[i]);
    let outs: Vec<Vec<(usize, RowOut)>> = seq
        .into_par_iter()
        .fold(
            || Work { s: Scratch::tracking(m, n), rb: RowBlocks::new(n, m), chain: vec![], out: vec![] },
            |mut wk, i| {
                // The blocks of row i: every ancestor's blocks, by their other side.
                wk.chain.clear();
                let mut a = tree.leaf[i];
                loop {
                    wk.chain.push(a);
                    if a == 0 {
                        break;
                    }
                    a = tree.parent[a as usize];
                }
                wk.chain.reverse();
                wk.rb.enter(&wk.chain, h, &hot, &inc, &mem, &shared, uniform.as_ref());
                let s = &mut wk.s;
                s.clear_tracked();
                s.rays = 0;
                s.steps = 0;
                let w = row_weights(&t, i);
                if uniform.is_some() {
                    let mut cut = RowCut { rb: &mut wk.rb, weight: &w, current: 0, landing: 0 };
                    crate::rays::shoot_row(&t, st, i, s, &mut cut);
                } else {
                    crate::rays::shoot_row(&t, st, i, s, &mut crate::transport::NoShortcut);
                }
                let rb = &mut wk.rb;
                let mut var = 0.0;
                let mut lost = 0u64;
                for &j in &s.touched {
                    let cut = rb.cut[j as usize];
                    let Some(k) = cut.block() else {
                        lost += 1;
                        continue;
                    };
                    let slot = rb.slot(k);
                    // A far block: the deposit lands on j's part of the other side.
                    let landing = if cut.is_far() { Some(rb.land(k, cut.position())) } else { None };
                    for mi in 0..m {
                        let f = s.acc[mi * n + j as usize];
                        rb.amount[slot * m + mi] += w[mi] * f;
                        if mi == 0 {
                            var += f * (1.0 - f);
                        }
                        if let Some(x) = landing {
                            rb.landed[x + mi] += w[mi] * f;
                        }
                    }
                }
                rb.end_row(&unit);
                if lost > 0 {
                    unplaced.fetch_add(lost, Ordering::Relaxed);
                }
                let esc: Vec<f64> = (0..m).map(|mi| w[mi] * s.esc[mi]).collect();
                progress(1);
                wk.out.push((i, (w, esc, s.rays, s.steps, var / st.rays_per_element as f64)));
                wk
            },
        )
        .map(|mut wk| {
            wk.rb.pop_to(0, &shared, &mem, &hot, uniform.as_ref());
            wk.out
        })
        .collect();
    let mut per_row: Vec<(usize, RowOut)> = outs.into_iter().flatten().collect();
    per_row.sort_unstable_by_key(|&(i, _)| i);
    let r = rows.len();
    let (mut weight, mut escape) = (vec![0.0; m * r], vec![0.0; m * r]);
    let (mut rays, mut steps, mut var) = (0u64, 0u64, 0.0);
    for (k, (_, (w, es, ry, sp, v))) in per_row.into_iter().enumerate() {
        for mi in 0..m {
            weight[mi * r + k] = w[mi];
            escape[mi * r + k] = es[mi];
        }
        rays += ry;
        steps += sp;
        var += v;
    }
    let sums = sums_tally.into_values();
    let se = if r > 0 { Some((var / r as f64).sqrt()) } else { None };
    let stats = Stats { rays, grid_steps: steps, standard_error: se, seconds: t0.elapsed().as_secs_f64() };
    let members = members_tally.into_values();
    let out = HierRows { patches: e.patch_count(), zones: e.zone_count(), matrices: m, band_matrix, rows, sums, unit, weight, escape, members, unplaced: unplaced.into_inner() };
    (out, stats, mem.members)
}

/// Joins hierarchical shards (any order) that cover every row once: the sums add (exact integers),
/// weights and escapes are concatenated.
pub fn merge(mut shards: Vec<HierRows>) -> Result<HierRows, Error> {
    shards.sort_by_key(|s| s.rows.start);
    let Some(first) = shards.first() else { return Err(Error::Merge("no shards given".into())) };
    let n = first.patches + first.zones;
    let mut next = 0;
    for s in &shards {
        if (s.patches, s.zones, s.matrices, &s.band_matrix, &s.unit, s.sums.len()) != (first.patches, first.zones, first.matrices, &first.band_matrix, &first.unit, first.sums.len()) {
            return Err(Error::Merge("the shards were computed from different elements or blocks".into()));
        }
        if s.rows.start != next {
            return Err(Error::Merge(format!("rows {next}..{} are missing or given twice (next shard starts at row {})", s.rows.start.max(next), s.rows.start)));
        }
        next = s.rows.end;
    }
    if next != n {
        return Err(Error::Merge(format!("rows {next}..{n} are missing")));
    }
    let m = first.matrices;
    if shards.iter().any(|s| s.members.len() != first.members.len()) {
        return Err(Error::Merge("the shards were computed from different blocks".into()));
    }
    let mut out = HierRows { rows: 0..n, sums: vec![0.0; first.sums.len()], members: vec![0.0; first.members.len()], weight: Vec::with_capacity(m * n), escape: Vec::with_capacity(m * n), unplaced: 0, ..first.clone() };
    for s in &shards {
        for (o, v) in out.members.iter_mut().zip(&s.members) {
            *o += v;
        }
        for (o, v) in out.sums.iter_mut().zip(&s.sums) {
            *o += v;
        }
        out.unplaced += s.unplaced;
    }
    for mi in 0..m {
        for s in &shards {
            let r = s.rows.len();
            out.weight.extend_from_slice(&s.weight[mi * r..(mi + 1) * r]);
            out.escape.extend_from_slice(&s.escape[mi * r..(mi + 1) * r]);
        }
    }
    Ok(out)
}
