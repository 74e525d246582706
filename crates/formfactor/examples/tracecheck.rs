//! The tracer against the exact ray-plane intersection: 256 x 65536 cosine rays from the lower of
//! two parallel unit squares (16 x 16 patches each) at distance D; every miss, extra hit or wrong
//! patch is counted. `cargo run --release -p zonal-formfactor --example tracecheck -- 0.5`
//! (measured: 0 of each; hit fraction 0.4152516 vs exact 0.415253).
mod common;
use common::quads;
use zonal_core::{DVec3, Elements, Ray};
use zonal_core::sampling::cosine_direction;
use zonal_core::sobol::RowSampler;
fn main() {
    let d: f64 = std::env::args().nth(1).unwrap().parse().unwrap();
    let k = 16;
    let mut e = Elements { bands: vec!["b".into()], ..Default::default() };
    quads(&mut e, DVec3::ZERO, DVec3::X, DVec3::Y, k, k);
    quads(&mut e, DVec3::new(0.0, 0.0, d), DVec3::Y, DVec3::X, k, k);
    let tr = zonal_trace::Tracer::new(&e);
    let (mut miss, mut extra, mut wrongpatch, mut hits, mut tot) = (0u64, 0u64, 0u64, 0u64, 0u64);
    for row in 0..256u64 {
        let s = RowSampler::new(99, row);
        for r in 0..(1u32 << 16) {
            let o = DVec3::new(s.get(r, 2), s.get(r, 3), 0.0);
            let dir = cosine_direction(DVec3::Z, s.get(r, 0), s.get(r, 1));
            let t = d / dir.z;
            let p = o + t * dir;
            let want = p.x > 0.0 && p.x < 1.0 && p.y > 0.0 && p.y < 1.0;
            let h = tr.closest_hit_skip(&Ray::new(o, dir), 1e-9, f64::INFINITY, u32::MAX);
            tot += 1;
            let got = h.is_some_and(|h| h.front && h.patch as usize >= 256);
            if want { hits += 1; }
            if want && !got { miss += 1; if miss < 5 { println!("miss o={o} p={p} h={h:?}"); } }
            if got && !want { extra += 1; }
            if let (true, Some(h)) = (got, h) { let j = h.patch as usize - 256; let (ix, iy) = ((p.y * k as f64) as usize, (p.x * k as f64) as usize); if j != iy * k + ix { wrongpatch += 1; } }
        }
    }
    println!("d={d}: rays {tot} hits {hits} missed {miss} extra {extra} wrong patch {wrongpatch}; fraction {}", hits as f64 / tot as f64);
}
