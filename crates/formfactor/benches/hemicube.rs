//! Hemi-cube factor time on a cornell-fog-sized element set (5 walls of a unit room, open front,
//! filled with Kt 1.5; cell size 1/k for k = 4, 6, 10: cornell-fog is k = 10, 500 patches + 1000
//! zones), at resolutions 32 and 64 (medians of 3 runs) and the default 128 at k = 10 (one run).
//! One JSON line per case. Run: `cargo bench -p zonal-formfactor --bench hemicube`.
use zonal_core::{DVec3, Elements, ZoneGrid, VACUUM};
use zonal_formfactor::{compute, smooth::smooth, Method, Settings};

fn room(k: usize) -> Elements {
    let mut e = Elements { bands: vec!["R".into(), "G".into(), "B".into()], ..Default::default() };
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    for (o, eu, ev) in [(DVec3::ZERO, z, x), (y, x, z), (DVec3::ZERO, x, y), (DVec3::ZERO, y, z), (x, z, y)] {
        let nrm = eu.cross(ev);
        for j in 0..k {
            for i in 0..k {
                let p = |a: usize, b: usize| o + eu * ((i + a) as f64 / k as f64) + ev * ((j + b) as f64 / k as f64);
                let base = e.vertices.len() as u32;
                for c in [p(0, 0), p(1, 0), p(1, 1), p(0, 1)] {
                    e.vertices.push(c.to_array());
                }
                e.patch_vertices.push([base, base + 1, base + 2, base + 3]);
                e.patch_area.push(1.0 / (k * k) as f64);
                e.patch_normal.push(nrm.to_array());
                e.patch_centroid.push(((p(0, 0) + p(1, 1)) * 0.5).to_array());
                e.patch_surface.push(0);
                e.patch_reflectance.extend([0.7; 3]);
                e.patch_emission.extend([0.0; 3]);
            }
        }
    }
    let c = 1.0 / k as f64;
    let g = ZoneGrid { origin: [0.0; 3], cell: [c; 3], dims: [k as u32; 3] };
    e.grid = Some(g);
    e.cell_zone = vec![VACUUM; g.cell_count()];
    for cell in 0..g.cell_count() {
        e.cell_zone[cell] = cell as u32;
        e.zone_cell.push(cell as u32);
        e.zone_kt.extend([1.5; 3]);
        e.zone_albedo.extend([0.8; 3]);
        e.zone_emission.extend([0.0; 3]);
        e.zone_volume.push(c * c * c);
    }
    e
}

fn main() {
    let mut cases: Vec<(usize, u32, usize)> = vec![];
    for k in [4usize, 6, 10] {
        for res in [32u32, 64] {
            cases.push((k, res, 3));
        }
    }
    cases.push((10, 128, 1));
    for (k, res, n) in cases {
        let e = room(k);
        let s = Settings { method: Method::Hemicube, hemicube_resolution: res, ..Settings::default() };
        let mut runs = vec![];
        for _ in 0..n {
            let t = std::time::Instant::now();
            let (mut f, st) = compute(&e, &s, 0..e.element_count(), &|_| {}).expect("valid");
            let est = t.elapsed().as_secs_f64();
            smooth(&mut f);
            runs.push((t.elapsed().as_secs_f64(), est, st.rays, st.grid_steps));
        }
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (total, est, rays, steps) = runs[runs.len() / 2];
        println!(
            "{{\"bench\":\"formfactors_hemicube\",\"resolution\":{res},\"elements\":{},\"patches\":{},\"zones\":{},\"seconds\":{total:.3},\"estimate_seconds\":{est:.3},\"rays\":{rays},\"rays_per_second\":{:.0},\"grid_steps_per_second\":{:.0},\"runs\":{n},\"threads\":{}}}",
            e.element_count(), e.patch_count(), e.zone_count(), rays as f64 / est, steps as f64 / est, rayon::current_num_threads()
        );
    }
}
