//! What each blendshape does, in words a user reads: the marker it moves most and how far, in
//! the mesh's frame (+Y up, the face looking down +Z). The same motion fixes which way a
//! blendshape's + points (`build` orients every fresh model by [`expected`]), and describes it
//! in `inspect` and the studio ("jaw_1: JAW8 moves 5.7 mm down and 4.1 mm back").

use serde::Serialize;

use crate::mesh::Similarity;
use crate::model::Model;

/// One blendshape's largest marker motion at +1 sigma.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeMotion {
    /// The blendshape, `<region>_<k>`.
    pub name: String,
    /// The region's marker that moves most.
    pub marker: String,
    /// Its motion at +1 sigma in the mesh's axes, in millimetres of the capture.
    pub mm: [f64; 3],
    /// Which way is out for that marker: from the face's vertical axis through the markers'
    /// centre towards the marker, across (x, z) and unit length; zero on the axis.
    pub outward: [f64; 3],
}

/// The largest marker motion of every region blendshape of `model`, seen through `similarity`
/// (the capture-to-mesh fit), in the order of the weights.
pub fn shape_motions(model: &Model, similarity: &Similarity) -> Vec<ShapeMotion> {
    let mean = model.mean();
    let points: Vec<[f64; 3]> = mean.chunks_exact(3).map(|c| similarity.point([c[0], c[1], c[2]])).collect();
    let n = points.len().max(1) as f64;
    let centre: [f64; 3] = std::array::from_fn(|a| points.iter().map(|p| p[a]).sum::<f64>() / n);
    let rotate = |v: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|j| similarity.rotation[i][j] * v[j]).sum::<f64>())
    };
    let mm = model.units.meters() * 1000.0;
    let mut out = Vec::new();
    for (r, region) in model.regions.iter().enumerate() {
        let first = model.offsets[r] / 3;
        for k in 0..region.components() {
            let v = region.vector(k);
            let moves =
                |m: usize| -> [f64; 3] { rotate(std::array::from_fn(|a| v[m * 3 + a] * region.sigmas[k] * mm)) };
            let norm = |d: [f64; 3]| d.iter().map(|x| x * x).sum::<f64>();
            // The first of equals, so the choice does not depend on rounding order.
            let most = (0..v.len() / 3).fold(0, |best, m| if norm(moves(m)) > norm(moves(best)) { m } else { best });
            let p = points[first + most];
            let across = [p[0] - centre[0], 0.0, p[2] - centre[2]];
            let len = norm(across).sqrt();
            let outward = if len > 0.0 { across.map(|x| x / len) } else { [0.0; 3] };
            out.push(ShapeMotion {
                name: format!("{}_{}", region.name, k + 1),
                marker: model.markers.get(first + most).cloned().unwrap_or_default(),
                mm: moves(most),
                outward,
            });
        }
    }
    out
}

/// Whether + of the blendshape is the way a user expects, the rule `build` orients by: + moves
/// its marker down, or out from the face's vertical axis where it moves more across the face
/// than up and down: how far it moves down plus half how far it moves out is positive. So +
/// opens the jaw (the chin goes down and back), lowers a brow and pushes the lips forward, and
/// mirrored regions agree. Where that nearly cancels (under a fifth of the motion), + moves it
/// out, else down, else (a jaw sliding sideways at the axis) towards +X, the face's left.
pub fn expected(m: &ShapeMotion) -> bool {
    let [x, y, z] = m.mm;
    let out = x * m.outward[0] + z * m.outward[2];
    let least = 0.2 * (x * x + y * y + z * z).sqrt();
    [0.5 * out - y, out, -y].into_iter().find(|s| s.abs() >= least).map_or(x > 0.0, |s| s > 0.0)
}

/// The motion in words: "JAW8 moves 5.7 mm down and 4.1 mm back", along the mesh's axes (left
/// is +X, the face's own left), those that move at least a quarter of the largest, largest first.
pub fn describe(m: &ShapeMotion) -> String {
    let [x, y, z] = m.mm;
    let mut parts = [
        (y.abs(), if y < 0.0 { "down" } else { "up" }),
        (z.abs(), if z > 0.0 { "forward" } else { "back" }),
        (x.abs(), if x > 0.0 { "to the left" } else { "to the right" }),
    ];
    parts.sort_by(|a, b| b.0.total_cmp(&a.0));
    let big = parts[0].0;
    let words: Vec<String> =
        parts.iter().filter(|p| p.0 >= 0.25 * big && p.0 > 0.0).map(|(v, w)| format!("{} mm {w}", round(*v))).collect();
    match words.as_slice() {
        [] => format!("{} does not move", m.marker),
        [one] => format!("{} moves {one}", m.marker),
        [rest @ .., last] => format!("{} moves {} and {last}", m.marker, rest.join(", ")),
    }
}

/// Whole millimetres from 10 mm, tenths from 0.1 mm, hundredths below.
fn round(mm: f64) -> String {
    match mm {
        m if m >= 10.0 => format!("{m:.0}"),
        m if m >= 0.1 => format!("{m:.1}"),
        m => format!("{m:.2}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(mm: [f64; 3], outward: [f64; 3]) -> ShapeMotion {
        ShapeMotion { name: "jaw_1".into(), marker: "CHIN".into(), mm, outward }
    }

    #[test]
    fn the_rule_points_plus_down_or_out_else_left() {
        let forward = [0.0, 0.0, 1.0];
        assert!(expected(&at([0.0, -6.0, -2.6], forward)), "the chin down and back: +");
        assert!(expected(&at([0.0, -5.4, -4.6], forward)), "and down and further back: +");
        assert!(!expected(&at([0.0, 5.0, -1.0], forward)), "up: -");
        assert!(expected(&at([0.0, 1.0, 4.0], forward)), "forward, out from the axis: +");
        assert!(!expected(&at([0.0, 1.0, -4.0], forward)), "back, in: -");
        // Mirrored markers moving the mirrored way agree.
        let (left, right) = ([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]);
        assert_eq!(expected(&at([1.4, 1.55, -0.7], left)), expected(&at([-1.4, 1.55, -0.7], right)));
        assert!(expected(&at([3.0, 1.0, 0.0], left)), "a left corner moving out: +");
        assert!(!expected(&at([-3.0, 1.0, 0.0], left)), "and in: -");
        assert!(expected(&at([3.0, 0.2, 0.1], forward)), "sideways at the axis: + is +X");
        assert!(!expected(&at([-3.0, 0.2, 0.1], forward)));
    }

    #[test]
    fn descriptions_name_the_marker_and_the_larger_motions() {
        let forward = [0.0, 0.0, 1.0];
        assert_eq!(describe(&at([0.1, -14.2, -3.6], forward)), "CHIN moves 14 mm down and 3.6 mm back");
        assert_eq!(describe(&at([2.0, 0.0, 0.0], forward)), "CHIN moves 2.0 mm to the left");
        assert_eq!(describe(&at([0.0; 3], forward)), "CHIN does not move");
        assert_eq!(
            describe(&at([-4.0, 2.0, 1.0], forward)),
            "CHIN moves 4.0 mm to the right, 2.0 mm up and 1.0 mm forward"
        );
    }
}
