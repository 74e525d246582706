use super::build::*;
use super::estimate::*;
use super::*;
use crate::validation::Builder;
use zonal_core::ZoneGrid;

/// A closed unit box of 4 x 4 patches a face, filled with a 16^3 grid of Kt 1.5.
fn medium_box() -> (Builder, ZoneGrid) {
    let mut b = Builder::new(1);
    b.closed_box(1.0, 4);
    let g = ZoneGrid { origin: [0.0; 3], cell: [0.0625; 3], dims: [16, 16, 16] };
    b.medium(g, &[1.5]);
    (b, g)
}

/// [`medium_box`] with the rounding noise voxelized media carry in its Kt, and its hierarchy.
fn fog() -> (Elements, Settings, Hierarchy) {
    let (mut b, _) = medium_box();
    for (k, kt) in b.e.zone_kt.iter_mut().enumerate() {
        *kt *= 1.0 + 1e-15 * (k % 3) as f64;
    }
    let s = Settings { rays_per_element: 16, ..Settings::default() };
    let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
    (b.e, s, h)
}

/// The spans' sums against the cells' one by one (`estimate_with(.., false)`): equal but for
/// rounding (every row's deposits are rounded to integer units once per row and block, and per
/// part landed on). Returns the grid steps of both.
fn spans_against_cells(e: &Elements, s: &Settings, h: &Hierarchy) -> (u64, u64) {
    let n = e.element_count();
    let (with, st_with, _) = estimate_with(e, s, h, 0..n, &|_| {}, true);
    let (without, st_without, _) = estimate_with(e, s, h, 0..n, &|_| {}, false);
    let total: f64 = without.sums.iter().sum();
    let diff: f64 = with.sums.iter().zip(&without.sums).map(|(a, b)| (a - b).abs()).sum();
    assert!(diff <= 1e-9 * total, "block sums differ by {diff} of {total}");
    // Own and landing estimates of every part, likewise.
    for (x, (a, b)) in with.members.iter().zip(&without.members).enumerate() {
        assert!((a - b).abs() <= 1e-9 * total, "{} estimate of part entry {}: {a} against {b}", ["own", "landing"][x % 2], x / 2);
    }
    assert!(without.members.iter().skip(1).step_by(2).sum::<f64>() > 0.0);
    assert_eq!(with.weight, without.weight);
    for (a, b) in with.escape.iter().zip(&without.escape) {
        assert!((a - b).abs() <= 1e-12 * total, "escape {a} against {b}");
    }
    assert_eq!((with.unplaced, without.unplaced), (0, 0));
    (st_with.grid_steps, st_without.grid_steps)
}

/// The elements under node `a`.
fn under(t: &Tree, a: u32) -> Vec<usize> {
    let (mut stack, mut out) = (vec![a], vec![]);
    while let Some(x) = stack.pop() {
        match t.child[x as usize] {
            [NONE, NONE] => out.push(t.element[x as usize] as usize),
            c => stack.extend(c),
        }
    }
    out
}

/// Asserts that every side of every far block holds only elements with `flag` or none (and,
/// with `one_subtree`, that the flagged elements form one subtree); returns the far blocks.
fn far_sides_are_all_or_none(h: &Hierarchy, flag: &[bool], what: &str, one_subtree: bool) -> usize {
    let t = &h.tree;
    let leaf = |x: u32| t.child[x as usize][0] == NONE;
    let mut far = 0;
    for &[a, c] in &h.blocks {
        if leaf(a) && leaf(c) {
            continue;
        }
        far += 1;
        for side in [a, c] {
            let m = under(t, side);
            let k = m.iter().filter(|&&i| flag[i]).count();
            assert!(k == 0 || k == m.len(), "a far block's side holds {k} {what} of {}", m.len());
        }
    }
    let count = flag.iter().filter(|&&f| f).count();
    assert!(!one_subtree || (0..t.child.len() as u32).any(|a| { let m = under(t, a); m.len() == count && m.iter().all(|&i| flag[i]) }), "the {what} are no subtree");
    far
}

/// A light (4 emitting patches in the middle of the top face of a closed box of 8 x 8 patches
/// a side): no side of a far block mixes emitting and other patches, and the light is one
/// subtree of its own.
#[test]
fn emitting_patches_never_share_a_far_block_side() {
    let mut b = Builder::new(1);
    b.closed_box(1.0, 8);
    let light: Vec<bool> = b.e.patch_centroid.iter().map(|c| c[1] > 0.99 && (0.25..0.5).contains(&c[0]) && (0.25..0.5).contains(&c[2])).collect();
    assert_eq!(light.iter().filter(|&&l| l).count(), 4);
    for (i, &l) in light.iter().enumerate() {
        b.e.patch_emission[i] = if l { 10.0 } else { 0.0 };
    }
    let h = build(&b.e, &Settings { rays_per_element: 16, ..Settings::default() }, usize::MAX).expect("hierarchy");
    assert!(far_sides_are_all_or_none(&h, &light, "emitting patches", true) > 0);
}

/// A flame (a 4 x 4 x 4 cube of emitting zones, across the octree's cuts) in a 16^3 grid of
/// smoke: no far block's side mixes flame and smoke (zones still split in space, so the flame
/// is no one subtree), and the flame's blocks are refined further than the smoke's.
#[test]
fn emitting_zones_never_share_a_far_block_side() {
    let (mut b, g) = medium_box();
    let p = b.e.patch_count();
    let mut flame = vec![false; b.e.element_count()];
    for k in 0..b.e.zone_count() {
        let c = g.cell_center(b.e.zone_cell[k]);
        let lit = (0..3).all(|a| (0.3125..0.5625).contains(&c[a]));
        flame[p + k] = lit;
        b.e.zone_albedo[k] = 0.5;
        b.e.zone_emission[k] = if lit { 10.0 } else { 0.0 };
    }
    assert_eq!(flame.iter().filter(|&&f| f).count(), 64);
    assert!((0..b.e.zone_count()).all(|k| b.e.zone_emits(k) == flame[p + k]));
    let s = Settings { rays_per_element: 16, ..Settings::default() };
    let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
    let far = far_sides_are_all_or_none(&h, &flame, "emitting zones", false);
    // Without emission the same grid has fewer blocks: the flame's are refined further.
    b.e.zone_emission.fill(0.0);
    let plain = build(&b.e, &s, usize::MAX).expect("hierarchy");
    assert!(far > 0 && h.blocks.len() > plain.blocks.len(), "{} blocks with the flame, {} without", h.blocks.len(), plain.blocks.len());
}

/// The shadow's spread between two flat boxes (a floor part and a ceiling part): `Kt` times the
/// lengths' spread in a uniform medium, about a column's own depth where a column hides the
/// centre line but not the corner lines, and 0 without a grid.
#[test]
fn shadow_spread_is_the_optical_depths_spread() {
    let (mut b, g) = medium_box();
    let node = |lo: [f64; 3], hi: [f64; 3]| Node { child: [NONE, NONE], element: NONE, lo: DVec3::from(lo), hi: DVec3::from(hi), class: Class::Cone, capacity: 0.0, kt_max: 0.0, emitting_zones: false };
    let (floor, ceiling) = (node([0.25, 0.01, 0.25], [0.75, 0.01, 0.75]), node([0.25, 0.99, 0.25], [0.75, 0.99, 0.75]));
    let kt_of = |e: &Elements| -> Vec<f64> { (0..e.element_count()).map(|i| if i < e.patch_count() { 0.0 } else { e.kt(i - e.patch_count(), 0) }).collect() };
    // UniformNodes: the centre and the lo-lo and hi-hi lines are 0.98 long, the mixed ones cross
    // the boxes' diagonals: sqrt(0.5^2 + 0.98^2 + 0.5^2).
    let want = 1.5 * ((0.5f64 * 0.5 + 0.98 * 0.98 + 0.5 * 0.5).sqrt() - 0.98);
    let got = shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling);
    assert!((got - want).abs() <= 1e-9 * want, "{got} against {want}");
    // A column of Kt 100 over cells 7 and 8 in x and z, all heights, the rest clear: the centre
    // line runs 0.98 m in it, the corner lines at x, z = 0.25 or 0.75 miss it.
    for k in 0..b.e.zone_count() {
        let c = g.cell_center(b.e.zone_cell[k]);
        let inside = (0.4375..0.5625).contains(&c[0]) && (0.4375..0.5625).contains(&c[2]);
        b.e.zone_kt[k] = if inside { 100.0 } else { 0.0 };
    }
    let column = shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling);
    assert!((column - 98.0).abs() <= 1e-6, "{column}");
    b.e.grid = None;
    assert_eq!(shadow_spread(&b.e, &kt_of(&b.e), &floor, &ceiling), 0.0);
}

#[test]
fn cut_entries_keep_block_part_and_reach() {
    assert_eq!(std::mem::size_of::<CellEntry>(), 8);
    assert_eq!(CellEntry::NONE.block(), None);
    assert_eq!(CellEntry::near(NONE), CellEntry::NONE);
    let near = CellEntry::near(NO_BLOCK - 1);
    assert_eq!((near.block(), near.is_far(), near.span()), (Some(NO_BLOCK - 1), false, None));
    for (k, position) in [(0, 0), (1, 7), (NO_BLOCK - 1, 5), (123_456, 3)] {
        let (below, above) = ([0, 17, 63], [62, 1, 0]);
        let c = CellEntry::far(k, position, below, above);
        assert_eq!((c.block(), c.is_far(), c.position(), c.span()), (Some(k), true, position, Some((below, above))));
        // No reach: no span, but the block and part stay.
        let c = CellEntry::far(k, position, [0; 3], [0; 3]);
        assert_eq!((c.block(), c.is_far(), c.position(), c.span()), (Some(k), true, position, None));
    }
    // Longer reaches are clamped (a smaller box is a span too), each axis on its own.
    let c = CellEntry::far(9, 2, [64, 300, 5], [u32::MAX, 63, 70]);
    assert_eq!(c.span(), Some(([63, 63, 5], [63, 63, 63])));
    assert_eq!((c.block(), c.position()), (Some(9), 2));
}

#[test]
fn spans_give_the_cells_sums_in_fewer_steps() {
    let (e, s, h) = fog();
    assert!(UniformNodes::new(&e, &h.tree, &Transport::new(&e).0.kt, 1).is_some(), "the fog is one uniform medium: spans expected");
    let (with, without) = spans_against_cells(&e, &s, &h);
    assert!(with < without, "{with} steps with spans, {without} without");
}

/// A medium of many densities with holes of vacuum (a smoke's kind) and one corner of one
/// density, in two band matrices: spans only inside the corner, cells one by one elsewhere,
/// the same sums.
#[test]
fn spans_give_the_cells_sums_in_uneven_media_with_vacuum() {
    let mut b = Builder::new(2);
    b.closed_box(1.0, 4);
    let grid = ZoneGrid { origin: [0.0; 3], cell: [0.0625; 3], dims: [16, 16, 16] };
    b.medium(grid, &[1.5, 0.5]);
    let e = &mut b.e;
    let corner = |[i, j, k]: [u32; 3]| i < 8 && j < 8 && k < 8;
    let mut z = 0;
    for c in 0..grid.cell_count() {
        let ijk = grid.coords(c as u32);
        let [i, j, k] = ijk;
        if !corner(ijk) && (i + 2 * j + 3 * k) % 7 == 0 {
            e.cell_zone[c] = zonal_core::VACUUM;
            continue;
        }
        let f = if corner(ijk) { 1.0 } else { 0.3 + 0.2 * ((i * 5 + j * 3 + k) % 9) as f64 };
        e.cell_zone[c] = z as u32;
        e.zone_cell[z] = c as u32;
        (e.zone_kt[2 * z], e.zone_kt[2 * z + 1]) = (1.5 * f, 0.5 * f);
        z += 1;
    }
    e.zone_cell.truncate(z);
    e.zone_kt.truncate(2 * z);
    e.zone_albedo.truncate(2 * z);
    e.zone_emission.truncate(2 * z);
    e.zone_volume.truncate(z);
    let s = Settings { rays_per_element: 16, ..Settings::default() };
    let h = build(&b.e, &s, usize::MAX).expect("hierarchy");
    let (t, _) = Transport::new(&b.e);
    assert_eq!(t.m, 2, "two band matrices");
    let u = UniformNodes::new(&b.e, &h.tree, &t.kt, t.m).expect("the corner is uniform");
    assert!(u.top.iter().any(|t| t[0] == NONE) && u.top.iter().any(|t| t[0] != NONE));
    let (with, without) = spans_against_cells(&b.e, &s, &h);
    assert!(with < without, "{with} steps with spans, {without} without");
}
