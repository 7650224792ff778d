//! Structural checks of a model read from a file: every size and index agrees with the others, so
//! that no later step (projection, propagation, reconstruction) indexes past an array, whatever a
//! tool or a hand did to the asset's JSON.

use super::{Child, Model, Subspace};

impl Model {
    /// Checks that the model's sizes and indices agree with each other; the error names the
    /// first part that does not.
    pub fn check(&self) -> Result<(), String> {
        let r = self.regions.len();
        let offsets = &self.offsets;
        if offsets.len() != r + 1 || offsets.first() != Some(&0) || offsets.windows(2).any(|w| w[1] < w[0]) {
            return Err(format!("the model's {} offsets do not start {r} regions at 0 in order", offsets.len()));
        }
        if offsets[r] != 3 * self.markers.len() {
            return Err(format!(
                "the model's regions cover {} coordinates, but its {} markers have {}",
                offsets[r],
                self.markers.len(),
                3 * self.markers.len()
            ));
        }
        let span = |i: usize| offsets[i + 1] - offsets[i];
        for (i, s) in self.regions.iter().enumerate() {
            check_space(s, r)?;
            if s.regions != [i] || s.dims() != span(i) {
                return Err(format!("region '{}' does not cover its own {} coordinates", s.name, span(i)));
            }
        }
        for (j, n) in self.nodes.iter().enumerate() {
            check_space(&n.space, r)?;
            let dims: usize = n.space.regions.iter().map(|&i| span(i)).sum();
            if dims != n.space.dims() {
                return Err(format!(
                    "node '{}' has {} coordinates, but its regions have {dims}",
                    n.space.name,
                    n.space.dims()
                ));
            }
            // Children come before their parents, so the hierarchy has no cycle.
            if n.children.iter().any(|c| match *c {
                Child::Region(i) => i >= r,
                Child::Node(k) => k >= j,
            }) {
                return Err(format!("node '{}' has a child that is not a region or an earlier node", n.space.name));
            }
        }
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(format!("the model's frame rate is {}", self.rate));
        }
        if let Some(s) = &self.stabilization {
            if s.reference.len() != 3 * s.labels.len() || s.reference.iter().any(|x| !x.is_finite()) {
                return Err(format!(
                    "the stabilization reference has {} values for {} markers",
                    s.reference.len(),
                    s.labels.len()
                ));
            }
        }
        Ok(())
    }
}

/// One PCA space's sizes: a basis of `components x dims`, a sigma and an eigenvalue per
/// component, finite values, and regions (of `regions`) in model order.
fn check_space(s: &Subspace, regions: usize) -> Result<(), String> {
    let (d, k) = (s.dims(), s.components());
    if s.basis.len() != k * d || s.eigenvalues.len() < k {
        return Err(format!(
            "'{}' has {} basis values and {} eigenvalues for {k} components of {d} coordinates",
            s.name,
            s.basis.len(),
            s.eigenvalues.len()
        ));
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&s.mean) || !finite(&s.basis) || !finite(&s.sigmas) || s.sigmas.iter().any(|&x| x < 0.0) {
        return Err(format!("'{}' has a value that is not a finite number (or a negative sigma)", s.name));
    }
    if s.regions.is_empty() || s.regions.windows(2).any(|w| w[1] <= w[0]) || s.regions.iter().any(|&i| i >= regions) {
        return Err(format!("'{}' covers regions that are not the model's, in order", s.name));
    }
    Ok(())
}
