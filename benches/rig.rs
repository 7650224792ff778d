//! Speed of solving a rig's weights at paper scale (`make bench`; figures in
//! docs/performance.md): 972,000 frames of 90 markers on a rig of 53 shapes (an ARKit-style
//! face), weights that rise and fall with most shapes at 0 at any moment, 0.15 mm noise, and the
//! gaps of `sample::long_take`, which do not repeat. A second run adds frequent short gaps (a
//! take full of occlusions: 10 frames starting at 1 in 80 frames per marker, so the set of
//! markers changes on most frames), the solve's hardest case for its warm start.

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

/// The rig at the markers and the performance on it.
struct Performance {
    /// The rig's shapes at the markers (mm per unit weight).
    basis: RigBasis,
    /// Marker displacements, `FRAMES x MARKERS x 3`.
    d: Vec<f32>,
    /// Which markers each frame has: the long take's gaps, and those with frequent short gaps.
    valid: Vec<bool>,
    frequent: Vec<bool>,
}

fn data() -> &'static Performance {
    static DATA: OnceLock<Performance> = OnceLock::new();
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
        let mut frequent = valid.clone();
        let mut gaps = Rng::new(77);
        for k in 0..MARKERS {
            let mut f = 0;
            while f < FRAMES {
                if gaps.below(80) == 0 {
                    (f..(f + 10).min(FRAMES)).for_each(|g| frequent[g * MARKERS + k] = false);
                    f += 10;
                } else {
                    f += 1;
                }
            }
        }
        Performance { basis, d, valid, frequent }
    })
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn solve_paper_scale(bencher: Bencher) {
    let p = data();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| p.basis.solve(&p.d, &p.valid, FRAMES).expect("solve"));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn solve_paper_scale_frequent_gaps(bencher: Bencher) {
    let p = data();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| p.basis.solve(&p.d, &p.frequent, FRAMES).expect("solve"));
}
