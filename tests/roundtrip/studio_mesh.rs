//! The face as the studio's page gets it: each region is tinted (and picked) where its markers
//! are, not over every vertex its blendshapes reach.

use crate::studio::Studio;

/// The parts of `/api/mesh` by name, as 32-bit words.
fn parts(s: &Studio) -> std::collections::HashMap<String, Vec<[u8; 4]>> {
    let info: serde_json::Value = serde_json::from_slice(&s.get("/api/info").1).unwrap();
    let bytes = s.get("/api/mesh").1;
    let mut words = bytes.chunks_exact(4).map(|w| [w[0], w[1], w[2], w[3]]);
    let mut out = std::collections::HashMap::new();
    for part in info["mesh_layout"].as_array().unwrap() {
        let (name, len) = (part[0].as_str().unwrap(), part[1].as_u64().unwrap() as usize);
        out.insert(name.to_string(), words.by_ref().take(len).collect());
    }
    out
}

#[test]
fn regions_are_tinted_where_their_markers_are() {
    let s = Studio::start(&[]);
    let p = parts(&s);
    let f = |k: &str| -> Vec<f32> { p[k].iter().map(|w| f32::from_le_bytes(*w)).collect() };
    let i = |k: &str| -> Vec<i32> { p[k].iter().map(|w| i32::from_le_bytes(*w)).collect() };
    let (mean, tint, markers, of) = (f("mean"), i("vertex_regions"), f("marker_mean"), i("marker_regions"));
    let d = |a: &[f32], b: &[f32]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt();
    let nearest = |v: &[f32]| {
        markers.chunks_exact(3).enumerate().map(|(j, m)| (d(v, m), j)).fold((f32::INFINITY, 0), |a, b| {
            if b.0 < a.0 {
                b
            } else {
                a
            }
        })
    };
    let mut spacing: Vec<f32> = markers
        .chunks_exact(3)
        .enumerate()
        .map(|(i, a)| {
            markers
                .chunks_exact(3)
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, b)| d(a, b))
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    spacing.sort_by(f32::total_cmp);
    let median = spacing[spacing.len() / 2];
    let mut far = (0f32, 0usize);
    for (v, (pos, &r)) in mean.chunks_exact(3).zip(&tint).enumerate() {
        let (dist, j) = nearest(pos);
        if r >= 0 {
            assert_eq!(r, of[j], "vertex {v} is tinted {r} but its nearest marker is of region {}", of[j]);
            assert!(dist <= 2.0 * median, "vertex {v} is tinted {dist} m from the nearest marker");
        }
        if dist > far.0 {
            far = (dist, v);
        }
    }
    assert_eq!(tint[far.1], -1, "the vertex farthest from every marker is tinted");
    let regions = of.iter().copied().max().unwrap() + 1;
    for r in 0..regions {
        assert!(tint.contains(&r), "region {r} has no tinted vertex");
    }
    let tinted = tint.iter().filter(|&&r| r >= 0).count() as f64 / tint.len() as f64;
    assert!(tinted < 0.6, "{:.0}% of the face is tinted", tinted * 100.0);
}
