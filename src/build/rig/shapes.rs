//! The rig's shapes at the bound markers: their range, which of them the markers can see, the
//! basis the solve works with, and what the solved weights do at the markers.

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::layout::RigSettings;
use crate::rig::{BoxQp, Held, RigBasis, RigFace, Solver};

/// A shape the solve did not solve for.
#[derive(Debug, Clone, Serialize)]
pub struct HeldShape {
    /// The shape.
    pub name: String,
    /// The weight it is held at in every frame.
    pub value: f64,
    /// Why: `"layout"` (named in `[rig] hold`) or `"unobservable"`.
    pub reason: &'static str,
    /// The farthest it moves a marker at weight 1 beyond what the other shapes can do (the
    /// capture's mm).
    pub moves_mm: f64,
}

/// Every shape of the rig at the markers, in the capture's millimetres: the layout's terms, the
/// residual, the visibility and the key tolerance are all given or reported in them, so a rig
/// scaled by its node, or modelled in other units, solves and reports the same.
pub(super) struct Shapes {
    names: Vec<String>,
    markers: usize,
    /// The rig's millimetres per millimetre of the capture (the similarity's scale).
    scale: f64,
    /// `B`, `(markers x 3) x shapes` row-major, the capture's mm per unit weight.
    b: Vec<f64>,
    /// Per shape, its range.
    pub bounds: Vec<[f64; 2]>,
    /// Per shape, the weight it is held at when it is held.
    hold_at: Vec<f64>,
    /// Per shape, the farthest it moves a marker beyond the shapes before it in order of size
    /// (mm), and whether `[rig] hold` names it.
    moves: Vec<f64>,
    named: Vec<bool>,
    exclusive: Vec<(usize, usize)>,
    /// The layout's ridge (mm² at the markers), visibility threshold and sparsity (mm).
    ridge: f64,
    observable: f64,
    sparsity: f64,
}

impl Shapes {
    /// The rig's shapes at `vertices` (one per marker, welded), with the layout's settings;
    /// `scale` is the rig's millimetres per millimetre of the capture.
    pub fn new(rig: &RigFace, vertices: &[usize], settings: &RigSettings, scale: f64) -> Result<Shapes> {
        let n = rig.names.len();
        if n == 0 {
            return Err(Error::Invalid("the rig's face has no morph targets to solve for".into()));
        }
        let markers = vertices.len();
        let mut b = vec![0.0; markers * 3 * n];
        for (k, &v) in vertices.iter().enumerate() {
            for j in 0..n {
                let d = rig.delta(j, v);
                for a in 0..3 {
                    b[(k * 3 + a) * n + j] = d[a] as f64 * 1000.0 / scale;
                }
            }
        }
        let index = |name: &str| rig.names.iter().position(|x| x == name);
        let bounds: Vec<[f64; 2]> =
            rig.names.iter().map(|name| settings.bounds.get(name).copied().unwrap_or([0.0, 1.0])).collect();
        let hold_at = (0..n)
            .map(|j| {
                let [lo, hi] = bounds[j];
                settings.hold.get(&rig.names[j]).copied().unwrap_or(rig.default_weights[j] as f64).clamp(lo, hi)
            })
            .collect();
        let named = rig.names.iter().map(|name| settings.hold.contains_key(name)).collect();
        let terms = settings.terms();
        let exclusive = settings.exclusive.iter().filter_map(|[a, c]| Some((index(a)?, index(c)?))).collect();
        let mut shapes = Shapes {
            names: rig.names.clone(),
            markers,
            scale,
            b,
            bounds,
            hold_at,
            moves: Vec::new(),
            named,
            exclusive,
            ridge: terms.ridge,
            observable: terms.observable_mm,
            sparsity: terms.sparsity_mm,
        };
        shapes.moves = shapes.beyond_others();
        Ok(shapes)
    }

    fn column(&self, j: usize) -> Vec<f64> {
        let n = self.names.len();
        self.b.iter().skip(j).step_by(n).copied().collect()
    }

    /// Per shape, the farthest marker motion left of its column once the best combination of
    /// the larger shapes (in order of their farthest marker motion, each taken with the signs
    /// its range allows; those `[rig] hold` names are left out) is taken out: a shape below
    /// the threshold is invisible alone or does nothing the others do not within the noise.
    /// Signs matter: `jaw_left` and `jaw_right` span one line but are no combination of each
    /// other within their ranges.
    fn beyond_others(&self) -> Vec<f64> {
        let n = self.names.len();
        let farthest = |c: &[f64]| c.chunks_exact(3).map(|p| p.iter().map(|x| x * x).sum::<f64>()).fold(0.0, f64::max);
        let columns: Vec<Vec<f64>> = (0..n).map(|j| self.column(j)).collect();
        let size: Vec<f64> = columns.iter().map(|c| farthest(c).sqrt()).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| size[b].total_cmp(&size[a]).then(a.cmp(&b)));
        let mut kept: Vec<usize> = Vec::new();
        let mut moves = vec![0.0; n];
        let mut solver = Solver::default();
        for j in order {
            let c = self.combination(&columns, &kept, j, &mut solver);
            let mut r = columns[j].clone();
            for (&i, &x) in kept.iter().zip(&c) {
                r.iter_mut().zip(&columns[i]).for_each(|(r, b)| *r -= x * b);
            }
            moves[j] = farthest(&r).sqrt();
            if !self.named[j] && moves[j] >= self.observable {
                kept.push(j);
            }
        }
        moves
    }

    /// The coefficients of the `kept` columns closest to column `j`, each of the sign its
    /// shape's range allows.
    fn combination(&self, columns: &[Vec<f64>], kept: &[usize], j: usize, solver: &mut Solver) -> Vec<f64> {
        let k = kept.len();
        if k == 0 {
            return Vec::new();
        }
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let mut h = vec![0.0; k * k];
        for (a, &i) in kept.iter().enumerate() {
            for (b, &l) in kept.iter().enumerate() {
                h[a * k + b] = dot(&columns[i], &columns[l]) + if a == b { 1e-9 } else { 0.0 };
            }
        }
        let g: Vec<f64> = kept.iter().map(|&i| dot(&columns[i], &columns[j])).collect();
        const WIDE: f64 = 1e6;
        let lo: Vec<f64> = kept.iter().map(|&i| if self.bounds[i][0] < 0.0 { -WIDE } else { 0.0 }).collect();
        let hi: Vec<f64> = kept.iter().map(|&i| if self.bounds[i][1] > 0.0 { WIDE } else { 0.0 }).collect();
        let (mut c, mut held) = (lo.clone(), vec![Held::Low; k]);
        match solver.solve(&BoxQp { h: &h, g: &g, lo: &lo, hi: &hi }, &mut c, &mut held) {
            Some(_) => c,
            None => vec![0.0; k],
        }
    }

    /// Per shape, its name and [`Shapes::beyond_others`]'s figure (mm).
    pub fn visibility(&self) -> Vec<(String, f64)> {
        self.names.iter().cloned().zip(self.moves.iter().copied()).collect()
    }

    /// Whether shape `j` is held: named in `[rig] hold`, or unobservable.
    fn is_held(&self, j: usize) -> bool {
        self.named[j] || self.moves[j] < self.observable
    }

    /// The basis of the shapes solved for, and the held shapes with their values.
    pub fn basis(&self) -> (RigBasis, Vec<(usize, f64)>) {
        let n = self.names.len();
        let free: Vec<usize> = (0..n).filter(|&j| !self.is_held(j)).collect();
        let held: Vec<(usize, f64)> = (0..n).filter(|&j| self.is_held(j)).map(|j| (j, self.hold_at[j])).collect();
        let b = self.b.chunks_exact(n).flat_map(|row| free.iter().map(move |&j| row[j])).collect();
        let at = |j: usize| free.iter().position(|&f| f == j);
        let basis = RigBasis {
            names: free.iter().map(|&j| self.names[j].clone()).collect(),
            markers: self.markers,
            b,
            lo: free.iter().map(|&j| self.bounds[j][0]).collect(),
            hi: free.iter().map(|&j| self.bounds[j][1]).collect(),
            lambda: self.ridge,
            sparsity: self.sparsity,
            exclusive: self.exclusive.iter().filter_map(|&(a, c)| Some((at(a)?, at(c)?))).collect(),
        };
        (basis, held)
    }

    /// Takes from the displacements, in place, what the held shapes do at their values (the
    /// same every frame), so that the solve sees only what the free shapes must explain.
    pub fn remove_held(&self, d: &mut [f32], held: &[(usize, f64)]) {
        let n = self.names.len();
        let fixed: Vec<f32> =
            self.b.chunks_exact(n).map(|row| held.iter().map(|&(j, v)| row[j] * v).sum::<f64>() as f32).collect();
        if fixed.iter().all(|&c| c == 0.0) {
            return;
        }
        d.par_chunks_mut(fixed.len().max(1)).for_each(|frame| {
            frame.iter_mut().zip(&fixed).for_each(|(x, c)| *x -= c);
        });
    }

    /// What the report says of each held shape.
    pub fn held_report(&self, held: &[(usize, f64)]) -> Vec<HeldShape> {
        held.iter()
            .map(|&(j, value)| HeldShape {
                name: self.names[j].clone(),
                value,
                reason: if self.named[j] { "layout" } else { "unobservable" },
                moves_mm: self.moves[j],
            })
            .collect()
    }

    /// Every shape's weight per frame, `frames x shapes`: the solved ones and the held ones.
    pub fn full_weights(&self, solved: &[f64], held: &[(usize, f64)], frames: usize) -> Vec<f64> {
        let n = self.names.len();
        let free: Vec<usize> = (0..n).filter(|&j| !self.is_held(j)).collect();
        let mut out = vec![0.0; frames * n];
        for (f, w) in out.chunks_exact_mut(n).enumerate() {
            for &(j, v) in held {
                w[j] = v;
            }
            for (i, &j) in free.iter().enumerate() {
                w[j] = solved[f * free.len() + i];
            }
        }
        out
    }

    /// What `weights` (one per shape of the rig) move each marker by, `markers x 3` (the
    /// capture's mm).
    pub fn displacement(&self, weights: &[f64]) -> Vec<f64> {
        let n = self.names.len();
        self.b.chunks_exact(n).map(|row| row.iter().zip(weights).map(|(b, w)| b * w).sum()).collect()
    }

    /// Every shape at the markers (mm per unit weight, as the solve sees them), with its range.
    pub fn at_markers(&self) -> super::keys::AtMarkers<'_> {
        super::keys::AtMarkers { b: &self.b, names: &self.names, bounds: &self.bounds }
    }

    /// `B` in metres per unit weight with each marker's transfer factor taken back out: what a
    /// unit weight moves the marker by in the capture's proportions, in the rig's frame.
    pub fn basis_metres(&self, scales: &[f64]) -> Vec<f64> {
        let n = self.names.len();
        self.b
            .chunks_exact(n)
            .enumerate()
            .flat_map(|(r, row)| row.iter().map(move |x| x * self.scale / 1000.0 / scales[r / 3]))
            .collect()
    }
}

/// The ratio of the largest to the smallest singular value of the solved shapes at the markers.
pub(super) fn condition(basis: &RigBasis) -> f64 {
    let (n, rows) = (basis.shapes(), basis.markers * 3);
    if n == 0 {
        return 1.0;
    }
    let b = nalgebra::DMatrix::from_row_slice(rows, n, &basis.b);
    let e = nalgebra::SymmetricEigen::new(b.transpose() * &b).eigenvalues;
    let (lo, hi) = (e.min().max(0.0), e.max());
    if lo > 0.0 {
        (hi / lo).sqrt()
    } else {
        f64::INFINITY
    }
}
