//! Solve time and iterations per method on a cornell-fog-sized system (N ~ 1500: 486 wall
//! patches, 1000 zones, Kt L = 1.5, reflectance 0.7, albedo 0.8, one glowing patch) and on the
//! stiff closed box (reflectance = albedo = 0.99, and 0.999999 for CG). Synthetic, exactly
//! conserving systems rounded to f32 (`zonal_solver::synthetic`). Prints one JSON line per case
//! with the median of 3 runs. Run: `cargo bench -p zonal-solver --bench solve`.
use std::time::Instant;
use zonal_solver::synthetic::closed_box;
use zonal_solver::{solve, BandInput, Limits, Method, Settings};

/// The bare product `sum_j G_ij (x_i - x_j)` over every row of an N = 4096 matrix (64 MiB, far
/// beyond the caches): matrix bytes per second, to compare with LIMITS.md (22 GB/s on 2 threads).
fn matvec() {
    let n = 4096;
    let g: Vec<f32> = (0..n * n).map(|k| ((k % 97) as f32) * 1e-3).collect();
    let (w, e) = (vec![1.0; n], vec![0.0; n]);
    let ex = zonal_solver::Exchange::new(n, &g, &w, &e).expect("shapes");
    let x: Vec<f64> = (0..n).map(|j| 1.0 + j as f64 * 1e-4).collect();
    let rows: Vec<usize> = (0..n).collect();
    let mut y = vec![0.0; n];
    let mut times = vec![];
    for _ in 0..7 {
        let t = Instant::now();
        for _ in 0..10 {
            ex.diff_rows(&rows, &x, &mut y);
        }
        times.push(t.elapsed().as_secs_f64() / 10.0);
    }
    times.sort_by(f64::total_cmp);
    println!("{{\"case\":\"matvec-diff\",\"n\":{n},\"threads\":{},\"seconds_median\":{:.5},\"matrix_gb_per_s\":{:.2}}}", rayon::current_num_threads(), times[3], (n * n * 4) as f64 / times[3] / 1e9);
}

/// The real cornell-fog system (band R) when `make formfactors` has made its artifacts.
fn real_cornell_fog() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../out/cornell-fog");
    let (ep, fp) = (dir.join("elements.zel"), dir.join("factors.zff"));
    if !(ep.exists() && fp.exists()) {
        println!("{{\"case\":\"cornell-fog\",\"skipped\":\"no out/cornell-fog/factors.zff: run make formfactors first\"}}");
        return;
    }
    let ef = zonal_format::elements::read(&ep, None).expect("elements");
    let f = zonal_format::factors::Factors::open(&fp, None).expect("factors");
    let m = f.matrix_of_band(0);
    let x = zonal_solver::Exchange::new(f.n(), f.g(m), f.weight(m), f.escape(m)).expect("shapes");
    let input = BandInput::from_elements(&ef.elements, 0).expect("materials");
    for method in [Method::GaussSeidel, Method::Jacobi, Method::Cg] {
        let settings = Settings { method, limits: Limits { tolerance: 1e-8, max_iterations: 200_000 } };
        let mut times = vec![];
        let mut last = None;
        for _ in 0..3 {
            let t = Instant::now();
            last = Some(solve(x, &input, &settings).expect("solvable"));
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let o = last.expect("ran");
        println!("{{\"case\":\"cornell-fog\",\"band\":\"R\",\"n\":{},\"method\":\"{}\",\"iterations\":{},\"relative_residual\":{:e},\"seconds_median\":{:.4}}}", f.n(), method.name(), o.iterations, o.relative_residual, times[1]);
    }
}

fn main() {
    matvec();
    real_cornell_fog();
    let fog = closed_box(9, 10, 1.5, 1.0, true);
    let stiff = closed_box(9, 10, 1.0, 1.0, false);
    let lit = |s: &zonal_solver::synthetic::Synthetic, rho: f64, om: f64| {
        let reflect: Vec<f64> = (0..s.n).map(|i| if i < s.patches { rho } else { om }).collect();
        let mut emission = vec![0.0; s.n];
        emission[s.patches / 2] = 31.4;
        BandInput::new(s.patches, reflect, emission).expect("valid")
    };
    let cases: Vec<(&str, &zonal_solver::synthetic::Synthetic, BandInput, Vec<Method>)> = vec![
        ("cornell-fog-sized", &fog, lit(&fog, 0.7, 0.8), vec![Method::GaussSeidel, Method::Jacobi, Method::Cg]),
        ("stiff-closed-box-0.99", &stiff, stiff.isothermal(0.99, 0.99, 1.0), vec![Method::GaussSeidel, Method::Jacobi, Method::Cg]),
        ("stiff-closed-box-0.999999", &stiff, stiff.isothermal(0.999999, 0.999999, 1.0), vec![Method::Cg]),
    ];
    for (name, sys, input, methods) in &cases {
        for &m in methods {
            let settings = Settings { method: m, limits: Limits { tolerance: 1e-8, max_iterations: 200_000 } };
            let mut times = vec![];
            let mut last = None;
            for _ in 0..3 {
                let t = Instant::now();
                let o = solve(sys.exchange(), input, &settings).expect("solvable");
                times.push(t.elapsed().as_secs_f64());
                last = Some(o);
            }
            times.sort_by(f64::total_cmp);
            let o = last.expect("ran");
            let gbytes = (sys.n * sys.n * 4) as f64 * o.iterations as f64 / times[1] / 1e9;
            println!(
                "{{\"case\":\"{name}\",\"n\":{},\"method\":\"{}\",\"iterations\":{},\"relative_residual\":{:e},\"converged\":{},\"seconds_median\":{:.4},\"matrix_gb_per_s\":{:.2}}}",
                sys.n,
                m.name(),
                o.iterations,
                o.relative_residual,
                o.converged,
                times[1],
                gbytes
            );
        }
    }
}
