//! Long takes for benchmarks at paper scale (Li and Deng captured 135 minutes at 120 Hz, 972,000
//! frames): the sample's noise-free marker motion played at a slowly varying speed, forward and
//! back, so no stretch repeats; fresh noise on every sample; and occlusions drawn independently
//! per marker and over time, so missing-marker patterns do not repeat either.
//!
//! Occlusions come in three kinds, at rates that leave about one frame in six with a face region
//! missing a marker (as in real facial captures):
//! - short gaps of single markers (a lip rolls in, a marker catches the light wrong);
//! - long dropouts of single markers (a marker falls off or leaves the capture volume);
//! - a patch of neighbours together (a hand in front of a cheek, the head turned away).

use rayon::prelude::*;

use super::{Rng, Sample, NOISE_MM};
use crate::error::{Error, Result};
use crate::mocap::Take;

/// Short single-marker gaps per face marker per frame, and their mean length (frames).
const SHORT: (f64, f64) = (5.5e-5, 14.0);
/// Long single-marker dropouts per face marker per frame, and their length range (frames).
const LONG: (f64, [usize; 2]) = (1.2e-6, [60, 1200]);
/// Patch occlusions per frame, their length range (frames), and the share of the region hidden.
const PATCH: (f64, [usize; 2], f64) = (3.5e-4, [24, 240], 0.6);
/// Head markers are hidden by short gaps at this fraction of the face markers' rate.
const HEAD_SHARE: f64 = 0.25;
/// Frames per noise block (each block has its own generator, so blocks run in parallel).
const BLOCK: usize = 4096;

/// A take of `frames` frames of all the sample's markers (see the module documentation), the
/// same for the same `seed` on any machine and thread count.
pub fn long_take(frames: usize, seed: u64) -> Result<Take> {
    generate(frames, seed, true)
}

/// [`long_take`] without occlusions: the same motion and noise with every marker seen, to
/// measure what gaps cost.
pub fn long_take_without_gaps(frames: usize, seed: u64) -> Result<Take> {
    generate(frames, seed, false)
}

fn generate(frames: usize, seed: u64, gaps: bool) -> Result<Take> {
    let sample = super::generate(seed)?;
    let base = base_motion(&sample);
    let m = sample.take.markers();
    let nb = sample.take.frames;
    if nb < 2 {
        return Err(Error::Invalid("the sample take is too short to play back".into()));
    }
    let mut take = Take::empty(sample.take.labels.clone(), sample.take.rate, sample.take.units, frames);
    let playhead = playhead(frames, nb, seed);
    take.positions.par_chunks_mut(BLOCK * m * 3).enumerate().for_each(|(b, block)| {
        let mut rng = Rng::new(seed ^ 0x6e6f_6973_6500_0000 ^ (b as u64).wrapping_mul(0x9e37_79b9));
        for (r, out) in block.chunks_exact_mut(m * 3).enumerate() {
            let p = playhead[b * BLOCK + r];
            let (i, s) = (p.floor() as usize, p.fract());
            let (a, c) = (&base[i.min(nb - 1) * m * 3..][..m * 3], &base[(i + 1).min(nb - 1) * m * 3..][..m * 3]);
            for ((o, &x), &y) in out.iter_mut().zip(a).zip(c) {
                let v = x + s * (y - x) + NOISE_MM * rng.normal();
                *o = ((v * 100.0).round() / 100.0) as f32;
            }
        }
    });
    take.valid.fill(true);
    if gaps {
        occlude(&mut take, &sample, seed);
    }
    take.normalize_gaps();
    Ok(take)
}

/// The sample's noise-free markers in the capture frame, `frames x markers x 3`.
fn base_motion(sample: &Sample) -> Vec<f64> {
    (0..sample.take.frames).flat_map(|f| sample.truth.markers_in_capture(f)).map(f64::from).collect()
}

/// Where in the sample each frame plays (fractional sample frame): speed between 0.6 and 1.4,
/// changing every few seconds, bouncing between the ends.
fn playhead(frames: usize, base: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed ^ 0x7370_6565_6400_0000);
    let end = (base - 1) as f64;
    let (mut p, mut dir) = (0.0f64, 1.0f64);
    let (mut speed, mut target, mut until) = (1.0f64, 1.0f64, 0usize);
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        if f >= until {
            target = rng.range(0.6, 1.4);
            until = f + 120 + rng.below(480);
        }
        speed += 0.02 * (target - speed);
        out.push(p);
        p += dir * speed;
        if p >= end {
            (p, dir) = (2.0 * end - p, -1.0);
        } else if p <= 0.0 {
            (p, dir) = (-p, 1.0);
        }
    }
    out
}

/// Frames until the next event of a Poisson process with `rate` per frame.
fn wait(rng: &mut Rng, rate: f64) -> usize {
    let u = 1.0 - rng.unit();
    (-u.ln() / rate).min(1e15) as usize
}

fn hide(take: &mut Take, k: usize, start: usize, len: usize) {
    let m = take.markers();
    for f in start..(start + len).min(take.frames) {
        take.valid[f * m + k] = false;
    }
}

fn occlude(take: &mut Take, sample: &Sample, seed: u64) {
    let heads: Vec<usize> = sample.layout.stabilize.iter().filter_map(|l| take.marker(l).ok()).collect();
    for k in 0..take.markers() {
        let mut rng = Rng::new(seed ^ 0x6761_7073_0000_0000 ^ (k as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a));
        let head = heads.contains(&k);
        let rate = if head { SHORT.0 * HEAD_SHARE } else { SHORT.0 };
        let mut f = wait(&mut rng, rate);
        while f < take.frames {
            let len = 1 + wait(&mut rng, 1.0 / SHORT.1).min(8 * SHORT.1 as usize);
            hide(take, k, f, len);
            f += len + wait(&mut rng, rate);
        }
        if head {
            continue;
        }
        let mut f = wait(&mut rng, LONG.0);
        while f < take.frames {
            let len = LONG.1[0] + rng.below(LONG.1[1] - LONG.1[0]);
            hide(take, k, f, len);
            f += len + wait(&mut rng, LONG.0);
        }
    }
    let regions: Vec<Vec<usize>> =
        sample.layout.regions.iter().map(|r| r.markers.iter().filter_map(|l| take.marker(l).ok()).collect()).collect();
    let mut rng = Rng::new(seed ^ 0x7061_7463_6800_0000);
    let mut f = wait(&mut rng, PATCH.0);
    while f < take.frames && !regions.is_empty() {
        let region = &regions[rng.below(regions.len())];
        let len = PATCH.1[0] + rng.below(PATCH.1[1] - PATCH.1[0]);
        for &k in region {
            if rng.unit() < PATCH.2 {
                hide(take, k, f, len);
            }
        }
        f += wait(&mut rng, PATCH.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_do_not_repeat_and_hit_about_one_frame_in_six() {
        let take = long_take(120_000, 7).unwrap();
        let sample = crate::sample::generate(1).unwrap();
        let resolved = sample.layout.resolve(&take).unwrap();
        let m = take.markers();
        let incomplete = |f: usize| resolved.regions.iter().flatten().any(|&k| !take.valid[f * m + k]);
        let share = (0..take.frames).filter(|&f| incomplete(f)).count() as f64 / take.frames as f64;
        assert!((0.12..0.22).contains(&share), "{share}");
        // The mask of one stretch of the sample's length never equals the next one's.
        let n = sample.take.frames * m;
        for s in 0..take.frames / sample.take.frames - 1 {
            assert_ne!(take.valid[s * n..(s + 1) * n], take.valid[(s + 1) * n..(s + 2) * n]);
        }
        assert_eq!(take, long_take(120_000, 7).unwrap());
    }
}
