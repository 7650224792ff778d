//! The procedural face mesh of the sample: a head-shaped ellipsoid grid with a nose, brow ridge,
//! cheekbones, lips, chin, eye openings and an open mouth slit, with UVs.
//!
//! Centimetres, +Y up, the face toward +Z, the subject's left at +X (the ICT-FaceKit convention).
//! Faces are quads (triangles at the poles), UVs are a longitude/latitude map with a seam at the
//! back of the head (so UV indices differ from vertex indices there).

/// Mouth line height (cm): the slit between the lips.
pub const MOUTH_Y: f64 = -5.15;
/// Half width of the mouth slit (cm).
pub const MOUTH_HALF_WIDTH: f64 = 2.3;
/// Eye centres (cm), subject's left first.
pub const EYES: [(f64, f64); 2] = [(3.1, 2.4), (-3.1, 2.4)];
/// Eye opening half extents (cm).
pub const EYE_RADII: (f64, f64) = (1.25, 0.42);

const RADII: (f64, f64, f64) = (7.6, 11.5, 9.8);
const ROWS: usize = 112;
const COLS: usize = 144;

/// A polygon mesh with a UV per polygon corner.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceMesh {
    /// `vertices x 3` positions (cm).
    pub positions: Vec<f32>,
    /// `uvs x 2` texture coordinates.
    pub uvs: Vec<f32>,
    /// Polygons: corner counts.
    pub face_sizes: Vec<u8>,
    /// Per corner: vertex index.
    pub corners: Vec<u32>,
    /// Per corner: UV index.
    pub corner_uvs: Vec<u32>,
    /// Per vertex: the position on the undisplaced ellipsoid, `(x, y)` in cm, which the sample
    /// uses as face coordinates for its facial actions.
    pub face_xy: Vec<[f64; 2]>,
}

impl FaceMesh {
    /// Number of vertices.
    pub fn vertices(&self) -> usize {
        self.positions.len() / 3
    }

    /// Position of vertex `v`.
    pub fn position(&self, v: usize) -> [f64; 3] {
        let p = &self.positions[v * 3..v * 3 + 3];
        [p[0] as f64, p[1] as f64, p[2] as f64]
    }

    /// The mesh as OBJ text, with a material library reference.
    pub fn to_obj(&self, mtl: &str) -> String {
        use std::fmt::Write;
        let mut s = String::with_capacity(self.positions.len() * 12 + self.corners.len() * 16);
        let _ = writeln!(s, "# orthoblend sample face: centimetres, +Y up, facing +Z");
        let _ = writeln!(s, "mtllib {mtl}\no face");
        for p in self.positions.chunks_exact(3) {
            let _ = writeln!(s, "v {:.4} {:.4} {:.4}", p[0], p[1], p[2]);
        }
        for t in self.uvs.chunks_exact(2) {
            let _ = writeln!(s, "vt {:.5} {:.5}", t[0], t[1]);
        }
        s.push_str("usemtl skin\n");
        let mut c = 0;
        for &n in &self.face_sizes {
            s.push('f');
            for k in c..c + n as usize {
                let _ = write!(s, " {}/{}", self.corners[k] + 1, self.corner_uvs[k] + 1);
            }
            s.push('\n');
            c += n as usize;
        }
        s
    }
}

/// Hermite step from 0 at `e0` to 1 at `e1` (either order).
pub(crate) fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn gauss(dx: f64, sx: f64, dy: f64, sy: f64) -> f64 {
    (-(dx * dx) / (2.0 * sx * sx) - (dy * dy) / (2.0 * sy * sy)).exp()
}

/// Outward relief of the face (cm) at face coordinates `(x, y)`.
fn relief(x: f64, y: f64) -> f64 {
    // Nose: a ridge from the bridge to the tip, a bulb, and the wings of the nostrils.
    let h = if y > 2.2 {
        0.5 * (-((y - 2.2) / 0.6).powi(2)).exp()
    } else if y > -2.6 {
        0.45 + 1.45 * ((2.2 - y) / 4.8).powf(1.5)
    } else {
        1.9 * (-((y + 2.6) / 0.5).powi(2)).exp()
    };
    let width = 0.55 + 0.35 * smoothstep(1.0, -2.6, y);
    let mut r = h * (-(x * x) / (2.0 * width * width)).exp();
    r += 0.6 * (gauss(x - 1.1, 0.45, y + 2.7, 0.45) + gauss(x + 1.1, 0.45, y + 2.7, 0.45));
    for (ex, ey) in EYES {
        r -= 0.9 * gauss(x - ex, 1.3, y - ey, 0.85); // socket
        r += 0.45 * gauss(x - ex, 0.9, y - ey, 0.5); // eyelids over the eyeball
        r += 0.5 * gauss(x - ex.signum() * 4.0, 1.3, y - 0.3, 1.3); // cheekbone
    }
    r += 0.45 * (-((y - 3.9) / 0.7).powi(2)).exp() * (-(x.abs() - 2.8).powi(2) / (2.0 * 2.5 * 2.5)).exp();
    r += 0.45 * gauss(x, 2.3, y + 4.7, 0.5); // upper lip
    r += 0.4 * gauss(x, 2.1, y + 5.6, 0.45); // lower lip
    r -= 0.2 * gauss(x, 2.6, y - MOUTH_Y, 0.25);
    r -= 0.25 * gauss(x, 1.8, y + 6.6, 0.45); // under the lower lip
    r += 0.5 * gauss(x, 1.6, y + 8.3, 1.0); // chin
    r
}

fn in_mouth(x: f64, y0: f64, y1: f64) -> bool {
    x.abs() < MOUTH_HALF_WIDTH && y0.min(y1) <= MOUTH_Y && y0.max(y1) > MOUTH_Y
}

fn in_eye(x: f64, y: f64) -> bool {
    EYES.iter().any(|&(ex, ey)| ((x - ex) / EYE_RADII.0).powi(2) + ((y - ey) / EYE_RADII.1).powi(2) < 1.0)
}

/// Builds the sample face mesh (deterministic; no randomness involved).
pub fn build() -> FaceMesh {
    let (a, b, c) = RADII;
    // Grid vertices: rows 1..ROWS-1 of latitude, COLS of longitude (phi = 0 faces +Z), then poles.
    let mut pos: Vec<[f64; 3]> = Vec::new();
    let mut xy: Vec<[f64; 2]> = Vec::new();
    for i in 1..ROWS {
        let theta = std::f64::consts::PI * i as f64 / ROWS as f64;
        for j in 0..COLS {
            let phi = std::f64::consts::TAU * j as f64 / COLS as f64;
            let p0 = [a * theta.sin() * phi.sin(), b * theta.cos(), c * theta.sin() * phi.cos()];
            // A narrower jaw and a forward chin: real faces are flatter than an ellipsoid.
            let front = smoothstep(1.0, 6.0, p0[2]);
            let lower = smoothstep(-2.0, -9.0, p0[1]);
            let mut p = [p0[0] * (1.0 - 0.18 * lower), p0[1], p0[2] + front * lower * 1.8];
            let n = {
                let g = [p0[0] / (a * a), p0[1] / (b * b), p0[2] / (c * c)];
                let l = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                [g[0] / l, g[1] / l, g[2] / l]
            };
            let r = front * relief(p0[0], p0[1]);
            for k in 0..3 {
                p[k] += r * n[k];
            }
            pos.push(p);
            xy.push([p0[0], p0[1]]);
        }
    }
    let top = pos.len();
    pos.push([0.0, b, 0.0]);
    xy.push([0.0, b]);
    let bottom = pos.len();
    pos.push([0.0, -b, 0.0]);
    xy.push([0.0, -b]);
    let grid = |i: usize, j: usize| ((i - 1) * COLS + j % COLS) as u32;

    // UVs: COLS + 1 columns so the seam at the back gets its own UVs.
    let mut uvs = Vec::new();
    for i in 1..ROWS {
        for j in 0..=COLS {
            uvs.push([j as f32 / COLS as f32, 1.0 - i as f32 / ROWS as f32]);
        }
    }
    let uv_grid = |i: usize, j: usize| ((i - 1) * (COLS + 1) + j) as u32;
    let uv_top = uvs.len() as u32;
    uvs.push([0.5, 1.0]);
    let uv_bottom = uvs.len() as u32;
    uvs.push([0.5, 0.0]);

    let mut faces: Vec<(Vec<u32>, Vec<u32>)> = Vec::new();
    for j in 0..COLS {
        faces.push((vec![top as u32, grid(1, j), grid(1, j + 1)], vec![uv_top, uv_grid(1, j), uv_grid(1, j + 1)]));
    }
    for i in 1..ROWS - 1 {
        for j in 0..COLS {
            let v = [grid(i, j), grid(i + 1, j), grid(i + 1, j + 1), grid(i, j + 1)];
            let front = v.iter().all(|&k| pos[k as usize][2] > 3.0);
            if front {
                let cx = v.iter().map(|&k| xy[k as usize][0]).sum::<f64>() / 4.0;
                let cy = v.iter().map(|&k| xy[k as usize][1]).sum::<f64>() / 4.0;
                let (y0, y1) = (xy[v[0] as usize][1], xy[v[1] as usize][1]);
                if in_mouth(cx, y0, y1) || in_eye(cx, cy) {
                    continue;
                }
            }
            faces.push((v.to_vec(), vec![uv_grid(i, j), uv_grid(i + 1, j), uv_grid(i + 1, j + 1), uv_grid(i, j + 1)]));
        }
    }
    for j in 0..COLS {
        faces.push((
            vec![bottom as u32, grid(ROWS - 1, j + 1), grid(ROWS - 1, j)],
            vec![uv_bottom, uv_grid(ROWS - 1, j + 1), uv_grid(ROWS - 1, j)],
        ));
    }

    // Drop vertices that only holes used, renumbering the rest in order.
    let mut used = vec![false; pos.len()];
    faces.iter().flat_map(|f| &f.0).for_each(|&v| used[v as usize] = true);
    let mut remap = vec![u32::MAX; pos.len()];
    let mut positions = Vec::new();
    let mut face_xy = Vec::new();
    for (v, &u) in used.iter().enumerate() {
        if u {
            remap[v] = face_xy.len() as u32;
            positions.extend(pos[v].iter().map(|&x| x as f32));
            face_xy.push(xy[v]);
        }
    }
    let mut uv_used = vec![false; uvs.len()];
    faces.iter().flat_map(|f| &f.1).for_each(|&t| uv_used[t as usize] = true);
    let mut uv_remap = vec![u32::MAX; uvs.len()];
    let mut uv_out = Vec::new();
    for (t, &u) in uv_used.iter().enumerate() {
        if u {
            uv_remap[t] = (uv_out.len() / 2) as u32;
            uv_out.extend_from_slice(&uvs[t]);
        }
    }
    let mut face_sizes = Vec::new();
    let mut corners = Vec::new();
    let mut corner_uvs = Vec::new();
    for (v, t) in faces {
        face_sizes.push(v.len() as u8);
        corners.extend(v.iter().map(|&k| remap[k as usize]));
        corner_uvs.extend(t.iter().map(|&k| uv_remap[k as usize]));
    }
    FaceMesh { positions, uvs: uv_out, face_sizes, corners, corner_uvs, face_xy }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_face_has_holes_and_enough_vertices() {
        let m = build();
        assert!(m.vertices() >= 10_000, "{}", m.vertices());
        // Boundary edges (used by one polygon) exist: the mouth slit and the eye openings.
        let mut edges = std::collections::HashMap::new();
        let mut c = 0;
        for &n in &m.face_sizes {
            let f = &m.corners[c..c + n as usize];
            for k in 0..f.len() {
                let (a, b) = (f[k], f[(k + 1) % f.len()]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
            c += n as usize;
        }
        let boundary: Vec<_> = edges.iter().filter(|(_, &n)| n == 1).map(|(e, _)| *e).collect();
        assert!(boundary.len() > 40, "{}", boundary.len());
        assert!(edges.values().all(|&n| n <= 2), "manifold");
        // Every boundary vertex is at the mouth or an eye.
        for (a, _) in boundary {
            let [x, y] = m.face_xy[a as usize];
            let near_mouth = (y - MOUTH_Y).abs() < 0.8 && x.abs() < MOUTH_HALF_WIDTH + 0.5;
            let near_eye = EYES.iter().any(|&(ex, ey)| (x - ex).abs() < 1.8 && (y - ey).abs() < 1.0);
            assert!(near_mouth || near_eye, "boundary vertex at {x}, {y}");
        }
        // The nose tip sticks out well in front of the cheeks.
        let z = |tx: f64, ty: f64| {
            let v = (0..m.vertices())
                .filter(|&v| m.position(v)[2] > 0.0)
                .min_by(|&a, &b| {
                    let d = |v: usize| (m.face_xy[v][0] - tx).powi(2) + (m.face_xy[v][1] - ty).powi(2);
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            m.position(v)[2]
        };
        assert!(z(0.0, -2.6) > z(4.0, -2.6) + 2.5);
    }
}
