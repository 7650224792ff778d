//! Region names from where each region sits on the face: the capture's axes
//! ([`crate::mesh::align::capture_axes`]) put every region's centre at a height between the chin
//! and the top of the face and a side across the symmetry plane, and the name follows the face's
//! parts there (forehead, brows and eyes, cheeks, lips, jaw). The hierarchy's groups become the
//! upper and the lower face. Without the axes (too few markers) the names stay neutral.

use crate::layout::Layout;
use crate::mesh::align::{self, Axes};
use crate::mocap::Take;

/// Each listed marker's mean position over the frames that see it, and its RMS motion about it.
fn means(take: &Take, markers: &[usize]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut sums = vec![([0.0f64; 3], [0.0f64; 3], 0usize); markers.len()];
    for f in 0..take.frames {
        for (s, &m) in sums.iter_mut().zip(markers) {
            if take.is_valid(f, m) {
                let p = take.position(f, m);
                (0..3).for_each(|a| (s.0[a], s.1[a]) = (s.0[a] + p[a] as f64, s.1[a] + (p[a] as f64).powi(2)));
                s.2 += 1;
            }
        }
    }
    let mean = |s: &([f64; 3], [f64; 3], usize)| s.0.map(|x| x / s.2.max(1) as f64);
    let motion = |s: &([f64; 3], [f64; 3], usize)| {
        let m = mean(s);
        (0..3).map(|a| (s.1[a] / s.2.max(1) as f64 - m[a] * m[a]).max(0.0)).sum::<f64>().sqrt()
    };
    (sums.iter().map(mean).collect(), sums.iter().map(motion).collect())
}

/// The name of a part of the face at height `v` (0 at the lowest marker, 1 at the highest) on
/// `side` ("left", "right" or "" across the middle).
fn part(v: f64, side: &str) -> String {
    // From the top down: the lowest height of each band, its part across the middle, at a side.
    const BANDS: [(f64, &str, &str); 5] = [
        (0.72, "forehead", "eyebrow"),
        (0.55, "nose", "eye"),
        (0.38, "cheek", "cheek"),
        (0.28, "upper_lip", "cheek"),
        (0.2, "lower_lip", "jaw"),
    ];
    let (_, middle, sided) = BANDS.iter().find(|b| v >= b.0).copied().unwrap_or((0.0, "jaw", "jaw"));
    if side.is_empty() {
        middle.to_string()
    } else {
        format!("{side}_{sided}")
    }
}

/// Names the regions of `layout` (each region's markers as indices into the stabilized `take`)
/// by where they sit, renames them in its nodes, and names its two groups `upper_face` and
/// `lower_face`; returns the axes and each region's mirror image, or `None` (names left as they
/// were) without the axes.
pub fn name(take: &Take, regions: &[Vec<usize>], layout: &mut Layout) -> Option<Named> {
    let all: Vec<usize> = regions.iter().flatten().copied().collect();
    let (points, motion) = means(take, &all);
    let (axes, _) = align::capture_axes(&points, &motion).ok()?;
    let n = points.len() as f64;
    let c: [f64; 3] = std::array::from_fn(|a| points.iter().map(|p| p[a]).sum::<f64>() / n);
    let along = |p: &[f64; 3], d: [f64; 3]| (0..3).map(|a| (p[a] - c[a]) * d[a]).sum::<f64>();
    let heights: Vec<f64> = points.iter().map(|p| along(p, axes.up)).collect();
    let (low, high) = heights.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
    let width = points.iter().map(|p| along(p, axes.left).abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
    let mut at = 0;
    let mut centres = Vec::with_capacity(regions.len());
    for r in regions {
        let k = r.len().max(1) as f64;
        let mine = &points[at..at + r.len()];
        at += r.len();
        let v = mine.iter().map(|p| (along(p, axes.up) - low) / (high - low).max(f64::MIN_POSITIVE)).sum::<f64>() / k;
        let h = mine.iter().map(|p| along(p, axes.left) / width).sum::<f64>() / k;
        centres.push((v, h));
    }
    let mut names: Vec<String> = Vec::with_capacity(regions.len());
    for &(v, h) in &centres {
        let side = if h > 0.3 {
            "left"
        } else if h < -0.3 {
            "right"
        } else {
            ""
        };
        let base = part(v, side);
        let taken = |s: &str| names.iter().any(|n| n == s);
        let name = (1..).map(|i| if i == 1 { base.clone() } else { format!("{base}_{i}") }).find(|s| !taken(s));
        names.push(name.unwrap_or(base));
    }
    rename(layout, &names, &centres);
    let mirrors = mirrors(&points, regions, c, axes.left);
    Some(Named { axes, mirrors })
}

/// What naming found: the face's axes, and per region its mirror image across the symmetry
/// plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Named {
    /// The face's axes.
    pub axes: Axes,
    /// Per region: the region holding the most twins of its markers (their mirror images'
    /// nearest markers, when nearer than half the markers' spacing), with how many of its
    /// markers have a twin there; `None` for a region with no twins.
    pub mirrors: Vec<Option<(usize, usize)>>,
}

/// The mirror image of each region (see [`Named::mirrors`]): `points` are the regions' markers
/// one after another, mirrored in the plane through `c` with normal `left`.
fn mirrors(points: &[[f64; 3]], regions: &[Vec<usize>], c: [f64; 3], left: [f64; 3]) -> Vec<Option<(usize, usize)>> {
    let distance = |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let nearest = |p: &[f64; 3], skip: Option<usize>| {
        points
            .iter()
            .enumerate()
            .filter(|(j, _)| Some(*j) != skip)
            .map(|(j, q)| (j, distance(p, q)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let spacing = points.iter().enumerate().filter_map(|(i, p)| nearest(p, Some(i))).map(|n| n.1).sum::<f64>()
        / points.len().max(1) as f64;
    let region_of: Vec<usize> = regions.iter().enumerate().flat_map(|(r, m)| std::iter::repeat_n(r, m.len())).collect();
    let mut at = 0;
    let mut out = Vec::with_capacity(regions.len());
    for r in regions {
        let mut counts = vec![0usize; regions.len()];
        for p in &points[at..at + r.len()] {
            let d: f64 = (0..3).map(|k| (p[k] - c[k]) * left[k]).sum();
            let mirrored: [f64; 3] = std::array::from_fn(|k| p[k] - 2.0 * d * left[k]);
            if let Some((j, _)) = nearest(&mirrored, None).filter(|n| n.1 < 0.5 * spacing) {
                counts[region_of[j]] += 1;
            }
        }
        at += r.len();
        let best = counts.iter().enumerate().max_by_key(|(_, &n)| n).filter(|(_, &n)| n > 0);
        out.push(best.map(|(k, &n)| (k, n)));
    }
    out
}

/// Renames `layout`'s regions to `names` (in its nodes too) and its groups by their regions'
/// mean height in `centres`: the higher `upper_face`, the lower `lower_face` (a group alone,
/// by where it sits against the face's regions).
fn rename(layout: &mut Layout, names: &[String], centres: &[(f64, f64)]) {
    let old: Vec<String> = layout.regions.iter().map(|r| r.name.clone()).collect();
    for (r, n) in layout.regions.iter_mut().zip(names) {
        r.name.clone_from(n);
    }
    let height = |child: &str| old.iter().position(|o| o == child).map(|i| centres[i].0);
    let groups: Vec<(usize, f64)> = layout
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.name.starts_with("group_"))
        .map(|(i, n)| {
            let h: Vec<f64> = n.children.iter().filter_map(|c| height(c)).collect();
            (i, h.iter().sum::<f64>() / h.len().max(1) as f64)
        })
        .collect();
    let mut group_names = Vec::new();
    let face = centres.iter().map(|c| c.0).sum::<f64>() / centres.len().max(1) as f64;
    match groups[..] {
        [(a, ha), (b, hb)] => {
            let (up, down) = if ha >= hb { (a, b) } else { (b, a) };
            group_names.push((layout.nodes[up].name.clone(), "upper_face".to_string()));
            group_names.push((layout.nodes[down].name.clone(), "lower_face".to_string()));
        }
        // One group, beside regions alone under the root: above or below the face's middle.
        [(a, h)] => {
            let name = if h >= face { "upper_face" } else { "lower_face" };
            group_names.push((layout.nodes[a].name.clone(), name.to_string()));
        }
        _ => {}
    }
    let new_name = |name: &str| -> Option<String> {
        old.iter()
            .position(|o| o == name)
            .map(|i| names[i].clone())
            .or_else(|| group_names.iter().find(|(from, _)| from == name).map(|(_, to)| to.clone()))
    };
    for node in &mut layout.nodes {
        if let Some(n) = new_name(&node.name) {
            node.name = n;
        }
        for child in &mut node.children {
            if let Some(n) = new_name(child) {
                *child = n;
            }
        }
    }
}
