//! Frames without data filled straight between the frames around them.

/// Fills, in `values` (`frames x n`, frame-major), every frame that `known` says has no data:
/// straight between the known frames around it, held from the nearest at either end. Returns
/// how many frames were filled; none when no frame is known.
pub(crate) fn fill<T>(values: &mut [T], n: usize, known: impl Fn(usize) -> bool) -> usize
where
    T: Copy + From<f32> + std::ops::Mul<Output = T> + std::ops::Add<Output = T>,
{
    let frames = values.len().checked_div(n).unwrap_or(0);
    let at: Vec<usize> = (0..frames).filter(|&f| known(f)).collect();
    let (Some(&first), Some(&last)) = (at.first(), at.last()) else { return 0 };
    let mut copy = |f: usize, from: usize| values.copy_within(from * n..(from + 1) * n, f * n);
    (0..first).for_each(|f| copy(f, first));
    (last + 1..frames).for_each(|f| copy(f, last));
    for pair in at.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        for f in a + 1..b {
            let u = (f - a) as f32 / (b - a) as f32;
            for j in 0..n {
                values[f * n + j] = values[a * n + j] * T::from(1.0 - u) + values[b * n + j] * T::from(u);
            }
        }
    }
    frames - at.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_frames_run_straight_between_their_neighbours_and_hold_at_the_ends() {
        // Frames 1 and 3 known, 0, 2 and 4 not.
        let mut w = vec![9.0f64, 9.0, 0.2, 1.0, 9.0, 9.0, 0.8, 0.0, 9.0, 9.0];
        assert_eq!(fill(&mut w, 2, |f| f % 2 == 1), 3);
        let want = [0.2, 1.0, 0.2, 1.0, 0.5, 0.5, 0.8, 0.0, 0.8, 0.0];
        assert!(w.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-7), "{w:?}");
        assert_eq!(fill(&mut w, 2, |_| false), 0, "nothing to fill from");
    }
}
