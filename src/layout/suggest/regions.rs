//! Regions from how markers move together: the stabilized face markers merged, two clusters at a
//! time, where the merge costs the least truncation error (what the union's first three
//! principal components leave, less what the two left apart: Ward's criterion with region PCA
//! for the variance), and only across spatial neighbours so that every region is one connected
//! patch (each marker's nearest neighbours, both ways). Markers that move as one merge at no
//! cost; a merge of parts that move apart costs the motion the components can no longer carry.
//! The merges above the regions give the hierarchy.

use crate::error::{Error, Result};
use crate::mocap::Take;

/// Frames the displacements are measured on (evenly spaced over the take).
const FRAMES: usize = 8192;

/// Each marker's nearest neighbours that it may share a region with.
const NEIGHBOURS: usize = 6;

/// The clustering of a stabilized take's face markers.
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// The markers clustered, as indices into the take.
    pub markers: Vec<usize>,
    /// Every merge, in order: the two clusters joined (indices: the markers' positions in
    /// `markers` are clusters 0..n, and merge k makes cluster n + k) and the truncation error
    /// it added.
    pub merges: Vec<(usize, usize, f64)>,
    /// The markers' displacement moments the merges were costed on, for the components.
    motion: Motion,
    /// Frames the moments were summed over.
    frames: usize,
}

impl Clustering {
    /// The partition into `count` regions (the merges undone from the last), each a list of
    /// indices into the take in the take's order, regions ordered by their first marker.
    pub fn cut(&self, count: usize) -> Vec<Vec<usize>> {
        let n = self.markers.len();
        let count = count.clamp(1, n);
        let mut members: Vec<Vec<usize>> = (0..n).map(|i| vec![self.markers[i]]).collect();
        let mut alive = vec![true; n];
        for &(a, b, _) in &self.merges[..(n - count).min(self.merges.len())] {
            let mut joined = std::mem::take(&mut members[a]);
            joined.append(&mut members[b]);
            alive[a] = false;
            alive[b] = false;
            members.push(joined);
            alive.push(true);
        }
        let mut out: Vec<Vec<usize>> =
            members.into_iter().zip(alive).filter(|(m, a)| *a && !m.is_empty()).map(|(m, _)| m).collect();
        for r in &mut out {
            r.sort_unstable();
        }
        out.sort_by_key(|r| r[0]);
        out
    }
}

/// Mean positions and displacement moments of the markers over `frames`: per marker its mean
/// and per pair the 3x3 sum of products of their displacements over frames where both are seen.
#[derive(Debug, Clone, PartialEq)]
struct Motion {
    means: Vec<[f64; 3]>,
    cross: Vec<[f64; 9]>,
}

fn motion(take: &Take, markers: &[usize], frames: &[usize]) -> Motion {
    let n = markers.len();
    let mut means = vec![[0.0; 3]; n];
    let mut counts = vec![0usize; n];
    for &f in frames {
        for (k, &m) in markers.iter().enumerate() {
            if take.is_valid(f, m) {
                let p = take.position(f, m);
                (0..3).for_each(|a| means[k][a] += p[a] as f64);
                counts[k] += 1;
            }
        }
    }
    for (mean, &c) in means.iter_mut().zip(&counts) {
        mean.iter_mut().for_each(|x| *x /= c.max(1) as f64);
    }
    let mut cross = vec![[0.0; 9]; n * n];
    let mut d = vec![[0.0f64; 3]; n];
    let mut seen = vec![false; n];
    for &f in frames {
        for (k, &m) in markers.iter().enumerate() {
            seen[k] = take.is_valid(f, m);
            if seen[k] {
                let p = take.position(f, m);
                d[k] = std::array::from_fn(|a| p[a] as f64 - means[k][a]);
            }
        }
        for i in (0..n).filter(|&i| seen[i]) {
            for j in (i..n).filter(|&j| seen[j]) {
                let c = &mut cross[i * n + j];
                for a in 0..3 {
                    for b in 0..3 {
                        c[a * 3 + b] += d[i][a] * d[j][b];
                    }
                }
            }
        }
    }
    Motion { means, cross }
}

/// Per region, the components kept while clustering (the paper's three).
const KEPT: usize = 3;

/// The eigenvalues of a region's displacement covariance, largest first.
fn eigenvalues(motion: &Motion, n: usize, frames: usize, members: &[usize]) -> Vec<f64> {
    let d = members.len() * 3;
    let mut cov = nalgebra::DMatrix::<f64>::zeros(d, d);
    for (p, &i) in members.iter().enumerate() {
        for (q, &j) in members.iter().enumerate() {
            let (a, b, flip) = if i <= j { (i, j, false) } else { (j, i, true) };
            let c = &motion.cross[a * n + b];
            for x in 0..3 {
                for y in 0..3 {
                    let v = if flip { c[y * 3 + x] } else { c[x * 3 + y] };
                    cov[(p * 3 + x, q * 3 + y)] = v / frames.max(1) as f64;
                }
            }
        }
    }
    let mut values: Vec<f64> = cov.symmetric_eigenvalues().iter().map(|v| v.max(0.0)).collect();
    values.sort_by(|a, b| b.total_cmp(a));
    values
}

impl Clustering {
    /// Components for each region of `partition` (indices into the take, as [`Clustering::cut`]
    /// gives them), `budget` in all: one each, then one at a time to the region whose next
    /// component carries the most variance (its eigenvalue: what it takes off the error).
    pub fn components(&self, partition: &[Vec<usize>], budget: usize) -> Vec<usize> {
        let n = self.markers.len();
        let values: Vec<Vec<f64>> = partition
            .iter()
            .map(|r| {
                let members: Vec<usize> = r.iter().filter_map(|m| self.markers.iter().position(|x| x == m)).collect();
                eigenvalues(&self.motion, n, self.frames, &members)
            })
            .collect();
        allocate(&values, budget)
    }
}

/// Spreads `budget` components over regions whose eigenvalues are `values`: one each, then to
/// the largest next eigenvalue.
fn allocate(values: &[Vec<f64>], budget: usize) -> Vec<usize> {
    let mut kept = vec![1usize; values.len()];
    for _ in values.len()..budget {
        let next = (0..values.len())
            .filter(|&r| kept[r] < values[r].len())
            .max_by(|&a, &b| values[a][kept[a]].total_cmp(&values[b][kept[b]]).then(b.cmp(&a)));
        match next {
            Some(r) => kept[r] += 1,
            None => break,
        }
    }
    kept
}

/// What a region costs: the variance (summed over frames, per marker) its first [`KEPT`]
/// components leave, from the displacement moments of its markers.
fn cost(motion: &Motion, n: usize, frames: usize, members: &[usize]) -> f64 {
    if members.len() * 3 <= KEPT {
        return 0.0;
    }
    eigenvalues(motion, n, frames, members)[KEPT..].iter().sum()
}

/// Clusters the `markers` of a stabilized `take`: see the module's comment.
pub fn cluster(take: &Take, markers: &[usize]) -> Result<Clustering> {
    let n = markers.len();
    if n < 2 {
        return Err(Error::Invalid(format!("{n} face markers are too few to group into regions")));
    }
    let step = take.frames.div_ceil(FRAMES).max(1);
    let frames: Vec<usize> = (0..take.frames).step_by(step).collect();
    let motion = motion(take, markers, &frames);
    // The neighbour graph: each marker and its nearest ones, both ways.
    let dist = |i: usize, j: usize| (0..3).map(|a| (motion.means[i][a] - motion.means[j][a]).powi(2)).sum::<f64>();
    let total = 2 * n - 1;
    let mut touch = vec![false; total * total];
    for i in 0..n {
        let mut others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
        others.sort_by(|&a, &b| dist(i, a).total_cmp(&dist(i, b)).then(a.cmp(&b)));
        for &j in others.iter().take(NEIGHBOURS) {
            touch[i * total + j] = true;
            touch[j * total + i] = true;
        }
    }
    // Merges that cost the least truncation error first, between clusters that touch: each
    // pair's cost is what the union leaves beyond its components less what the two left apart.
    let mut members: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    let mut own: Vec<f64> = vec![0.0; n];
    let mut alive = vec![true; n];
    let mut pair_cost: std::collections::BTreeMap<(usize, usize), f64> = std::collections::BTreeMap::new();
    let union_cost = |members: &[Vec<usize>], a: usize, b: usize| {
        let joined: Vec<usize> = members[a].iter().chain(&members[b]).copied().collect();
        cost(&motion, n, frames.len(), &joined)
    };
    for a in 0..n {
        for b in a + 1..n {
            if touch[a * total + b] {
                pair_cost.insert((a, b), union_cost(&members, a, b));
            }
        }
    }
    let mut merges = Vec::with_capacity(n - 1);
    for c in n..total {
        let best = pair_cost
            .iter()
            .map(|(&(a, b), &u)| (u - own[a] - own[b], a, b, u))
            .min_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        // Clusters apart from every other (a face in pieces a gap separates) join last, by cost.
        let (increase, a, b, u) = match best {
            Some(x) => x,
            None => {
                let live: Vec<usize> = (0..c).filter(|&k| alive[k]).collect();
                let Some(x) = live
                    .iter()
                    .flat_map(|&a| live.iter().filter(move |&&b| b > a).map(move |&b| (a, b)))
                    .map(|(a, b)| {
                        let u = union_cost(&members, a, b);
                        (u - own[a] - own[b], a, b, u)
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                else {
                    break;
                };
                x
            }
        };
        merges.push((a, b, increase));
        let joined: Vec<usize> = members[a].iter().chain(&members[b]).copied().collect();
        members.push(joined);
        own.push(u);
        alive[a] = false;
        alive[b] = false;
        alive.push(true);
        pair_cost.retain(|&(x, y), _| x != a && x != b && y != a && y != b);
        for o in (0..c).filter(|&o| alive[o]) {
            let t = touch[a * total + o] || touch[b * total + o];
            touch[c * total + o] = t;
            touch[o * total + c] = t;
            if t {
                pair_cost.insert((o, c), union_cost(&members, o, c));
            }
        }
    }
    Ok(Clustering { markers: markers.to_vec(), merges, motion, frames: frames.len() })
}
