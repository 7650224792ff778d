//! Speed of solving a rig's weights at paper scale (`make bench`; figures in
//! docs/performance.md): 972,000 frames of 90 markers on a rig of 53 shapes (an ARKit-style
//! face), weights that rise and fall with most shapes at 0 at any moment, 0.15 mm noise, and the
//! gaps of `sample::long_take`, which do not repeat.

use divan::counter::ItemsCount;
use divan::Bencher;
use orthoblend::rig::RigBasis;
use orthoblend::sample::Rng;
use std::sync::OnceLock;

const FRAMES: usize = 972_000;
const MARKERS: usize = 90;
const SHAPES: usize = 53;

fn main() {
    divan::main();
}

/// The rig at the markers (mm per unit weight) and the performance: displacements and validity.
fn data() -> &'static (RigBasis, Vec<f32>, Vec<bool>) {
    static DATA: OnceLock<(RigBasis, Vec<f32>, Vec<bool>)> = OnceLock::new();
    DATA.get_or_init(|| {
        let mut rng = Rng::new(5);
        // Each shape moves a few markers by up to 8 mm and the rest a little.
        let b: Vec<f64> = (0..MARKERS * 3 * SHAPES)
            .map(|i| {
                let (marker, shape) = (i / (3 * SHAPES), i % SHAPES);
                let near = (marker * 7 + shape * 3) % 17 < 4;
                rng.normal() * if near { 4.0 } else { 0.3 }
            })
            .collect();
        let basis = RigBasis {
            names: (0..SHAPES).map(|j| format!("shape{j}")).collect(),
            markers: MARKERS,
            b,
            lo: vec![0.0; SHAPES],
            hi: vec![1.0; SHAPES],
            lambda: 1e-3,
            sparsity: orthoblend::layout::RigSettings::SPARSITY_MM,
            exclusive: Vec::new(),
        };
        let take = orthoblend::sample::long_take(FRAMES, 1).expect("take");
        let m = take.markers();
        let mut valid = Vec::with_capacity(FRAMES * MARKERS);
        for f in 0..FRAMES {
            valid.extend_from_slice(&take.valid[f * m..f * m + MARKERS]);
        }
        let mut d = vec![0f32; FRAMES * MARKERS * 3];
        let mut w = vec![0.0; SHAPES];
        for f in 0..FRAMES {
            let t = f as f64 / 120.0;
            for (j, w) in w.iter_mut().enumerate() {
                let speed = 0.3 + 0.05 * j as f64;
                *w = ((t * speed + j as f64 * 0.7).sin() * 1.6 - 0.8).clamp(0.0, 1.0);
            }
            for (r, row) in basis.b.chunks_exact(SHAPES).enumerate() {
                let x: f64 = row.iter().zip(&w).map(|(b, w)| b * w).sum();
                d[f * MARKERS * 3 + r] = (x + 0.15 * rng.normal()) as f32;
            }
        }
        (basis, d, valid)
    })
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn solve_paper_scale(bencher: Bencher) {
    let (basis, d, valid) = data();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| basis.solve(d, valid, FRAMES).expect("solve"));
}
