//! The layout suggested from the capture itself, on captures made from the shared Live Link Face
//! performances played on the ICT rig with the markers of `docs/ict-layout.toml` (noise, gaps
//! that do not repeat, the captured head motion and a seated sway).

use crate::real;

/// The labels of a head set.
fn head_of(take: &orthoblend::mocap::Take) -> (Vec<String>, orthoblend::layout::suggest::HeadSet) {
    let head = orthoblend::layout::suggest::head::find(take).unwrap();
    (head.markers.iter().map(|&m| take.labels[m].clone()).collect(), head)
}

/// The head set of each capture is exactly its four rigid head markers: not the forehead's,
/// which the face moves only now and then and by a fraction of a millimetre, nor the jaw's,
/// which move rigidly with the jaw.
#[test]
fn the_head_set_is_exactly_the_rigid_markers_of_real_performances() {
    for (file, seed) in [("facial.csv", 3), ("apfel.csv", 2), ("alex_rom_3.csv", 1), ("S88-001.csv", 4)] {
        let Some(p) = real::performance(file, seed) else { return };
        let (labels, head) = head_of(&p.played.take);
        assert_eq!(labels, ["HEAD1", "HEAD2", "HEAD3", "HEAD4"], "{file}: {head:?}");
        // Their residuals from the rigid fit are the noise's, and the next marker's is not.
        assert!(head.slow.iter().all(|&s| s < 1.3), "{file}: {head:?}");
        assert!(head.runner_up.is_some_and(|(_, s)| s > 1.3), "{file}: {head:?}");
    }
}

/// A vendor's sparser set (32 face markers, six head markers `root-1` to `root-6` over the
/// skull) gives its six head markers and nothing else.
#[test]
fn the_head_set_of_a_sparser_vendor_set_is_its_six_head_markers() {
    let Some(p) = real::performance_with("facial.csv", 5, crate::common::vendor_layout()) else { return };
    assert_eq!(p.played.take.markers(), 38);
    let (labels, head) = head_of(&p.played.take);
    assert_eq!(labels, ["root-1", "root-2", "root-3", "root-4", "root-5", "root-6"], "{head:?}");
}

/// In `S07-001` the forehead never moves: its markers stay with the skull within the noise, so
/// the one take cannot tell them from it. They join the head markers, which are all there.
#[test]
fn a_forehead_that_never_moves_joins_the_head_set_of_its_take() {
    let Some(p) = real::performance("S07-001.csv", 1) else { return };
    let (labels, head) = head_of(&p.played.take);
    assert!(["HEAD1", "HEAD2", "HEAD3", "HEAD4"].iter().all(|h| labels.iter().any(|l| l == h)), "{labels:?}");
    assert!(labels.iter().all(|l| l.starts_with("HEAD") || l.starts_with("FH")), "{labels:?}: {head:?}");
}

/// The suggested regions of a take against a hand-written layout's, on the take's last fifth
/// fitted on the rest: the RMSE of each, and the suggestion's components.
fn regions_against(take: &orthoblend::mocap::Take, hand: &orthoblend::layout::Layout) -> (f64, f64, usize, usize) {
    use orthoblend::layout::suggest::{choose, head, regions, score};
    let found = head::find(take).unwrap();
    let mut stable = take.clone();
    orthoblend::mocap::stabilize::stabilize(&mut stable, &found.markers).unwrap();
    let face: Vec<usize> = (0..take.markers()).filter(|m| !found.markers.contains(m)).collect();
    let clustering = regions::cluster(&stable, &face).unwrap();
    let chosen = choose::choose(&stable, &found.markers, &clustering, 4..=16, choose::PAPER_BUDGET).unwrap();
    let mut by_hand = take.clone();
    let resolved = hand.resolve(&by_hand).unwrap();
    orthoblend::mocap::stabilize::stabilize(&mut by_hand, &resolved.stabilize).unwrap();
    let split = orthoblend::model::holdout_split(take.frames, 0.8).unwrap();
    let theirs = score::held_out_rmse(&by_hand, hand, split).unwrap();
    (chosen.rmse, theirs, chosen.components.iter().sum(), chosen.regions.len())
}

/// The regions found from how markers move, with the paper's 30 components spread where they
/// carry the most, reconstruct held-out frames no worse than the hand-written layout's ten
/// regions of three (within 5%), on the sample and on two real performances.
#[test]
fn suggested_regions_reconstruct_held_out_frames_as_well_as_the_hand_layout() {
    let sample = orthoblend::sample::generate(1).unwrap();
    let mut cases = vec![("the sample".to_string(), sample.take, sample.layout)];
    for (file, seed) in [("facial.csv", 3), ("alex_rom_3.csv", 1)] {
        let Some(p) = real::performance(file, seed) else { return };
        cases.push((file.to_string(), p.played.take, p.layout));
    }
    for (what, take, hand) in cases {
        let (ours, theirs, components, count) = regions_against(&take, &hand);
        eprintln!("{what}: {count} regions, {components} components: {ours:.4} against the hand layout's {theirs:.4}");
        assert!(components <= 30, "{what}: {components} components");
        assert!(ours <= 1.05 * theirs, "{what}: {ours} against the hand layout's {theirs}");
    }
}

/// How much propagation helps with `layout` on `take` (analyze's held-out check): the better
/// estimator's mean RMSE of the other regions over theirs left at the mean.
fn propagation_ratio(take: &orthoblend::mocap::Take, layout: &orthoblend::layout::Layout) -> f64 {
    let (_, analysis) = orthoblend::model::analyze(take.clone(), layout).unwrap();
    let r = &analysis.propagation.regions;
    let mean = |f: &dyn Fn(&orthoblend::model::RegionCheck) -> f64| r.iter().map(f).sum::<f64>() / r.len() as f64;
    mean(&|x| x.projection).min(mean(&|x| x.conditional)) / mean(&|x| x.without)
}

/// Propagation through the suggested hierarchy helps at least as much as through the
/// hand-written layout's (its with/without ratio within 5% of theirs), on the sample and a real
/// performance.
#[test]
fn the_suggested_hierarchy_propagates_as_well_as_the_hand_layout() {
    let sample = orthoblend::sample::generate(1).unwrap();
    let mut cases = vec![("the sample".to_string(), sample.take, sample.layout)];
    let Some(p) = real::performance("facial.csv", 3) else { return };
    cases.push(("facial.csv".to_string(), p.played.take, p.layout));
    for (what, take, hand) in cases {
        let suggested = orthoblend::layout::suggest::suggest(std::slice::from_ref(&take), &Default::default()).unwrap();
        let (ours, theirs) = (propagation_ratio(&take, &suggested.layout), propagation_ratio(&take, &hand));
        eprintln!(
            "{what}: propagation leaves {ours:.3} of the error with the suggestion, {theirs:.3} with the hand layout"
        );
        assert!(ours <= 1.05 * theirs, "{what}: {ours} against the hand layout's {theirs}");
    }
}

/// Distances (mm, sorted) from each marker's suggested vertex to its true vertex on `mesh` (in
/// cm, the ICT numbering), and the suggestion's binding.
fn bound_against(
    take: &orthoblend::mocap::Take,
    truth: &orthoblend::layout::Layout,
    mesh: &orthoblend::mesh::Mesh,
) -> (Vec<f64>, orthoblend::layout::suggest::SuggestedBinding) {
    let mut suggested = orthoblend::layout::suggest::suggest(std::slice::from_ref(take), &Default::default()).unwrap();
    let binding = suggested.bind(mesh, None).unwrap().clone();
    let at = |v: usize| mesh.position(v).map(f64::from);
    let mut errors: Vec<f64> = binding
        .markers
        .iter()
        .map(|m| {
            let (a, b) = (at(m.vertex), at(truth.bind[&m.label]));
            10.0 * (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    (errors, binding)
}

/// With no marker bound, the capture's markers land on their own vertices of the ICT face the
/// performance was played on: the median within 2 mm of the true vertex, 95% within 5 mm; the
/// mesh's units are found from its size. On another ICT identity they land near theirs.
#[test]
fn markers_find_their_vertices_with_no_marker_bound() {
    let Some(p) = real::performance("facial.csv", 3) else { return };
    for name in ["generic_neutral_mesh.obj", "identities/identity-seed11.obj"] {
        let Some(mesh) = real::ict(name) else { return };
        let (errors, binding) = bound_against(&p.played.take, &p.layout, &mesh);
        let (median, p95) = (errors[errors.len() / 2], errors[errors.len() * 95 / 100]);
        eprintln!(
            "{name}: median {median:.2} mm, 95% within {p95:.2} mm, worst {:.2}; fit {:.3} cm RMS, asymmetry {:.3}, frame {:?}",
            errors[errors.len() - 1],
            binding.alignment.rms,
            binding.alignment.asymmetry,
            binding.frame
        );
        assert_eq!(binding.mesh_units, (orthoblend::mocap::Units::Centimeters, true));
        // On another face the fit is a similarity: where the faces differ in shape (the nose,
        // the jaw line) the markers land a few millimetres from their vertices.
        let (a, b) = if name.starts_with("generic") { (2.0, 5.0) } else { (4.5, 10.0) };
        assert!(median <= a && p95 <= b, "{name}: median {median} mm, 95th percentile {p95} mm");
    }
}

/// A build with no layout at all (the layout suggested from the capture and bound to the mesh)
/// gives a face whose dense error against the truth is within 15% of the hand-written layout's,
/// on the ICT head and a real performance.
#[test]
fn a_build_with_no_layout_is_as_good_as_with_the_hand_layout() {
    let Some(p) = real::performance("facial.csv", 3) else { return };
    let Some(mesh) = real::ict("generic_neutral_mesh.obj") else { return };
    let mut suggested =
        orthoblend::layout::suggest::suggest(std::slice::from_ref(&p.played.take), &Default::default()).unwrap();
    suggested.bind(&mesh, None).unwrap();
    // What build reads is the file it writes.
    let layout =
        orthoblend::layout::Layout::parse(&suggested.to_toml(), std::path::Path::new("face.layout.toml")).unwrap();
    let ours = real::asset_error(&p, &real::build(&p, &mesh, &layout, None).asset, &mesh);
    let theirs = real::asset_error(&p, &real::build(&p, &mesh, &p.layout, None).asset, &mesh);
    eprintln!("no layout: {:.3} mm mean, {:.3} p95; the hand layout: {:.3}, {:.3}", ours.0, ours.1, theirs.0, theirs.1);
    assert!(ours.0 <= 1.15 * theirs.0, "{ours:?} against the hand layout's {theirs:?}");
}

/// Regions are named by where they sit: a region of mostly left (right) brow, eye and cheek
/// markers is a `left_` (`right_`) one, the top of the face a forehead or a brow, and on the
/// sample the jaw's markers a jaw; the groups above them are the upper and lower face.
#[test]
fn suggested_regions_are_named_by_where_they_sit() {
    let sample = orthoblend::sample::generate(1).unwrap();
    let mut cases = vec![("the sample".to_string(), sample.take)];
    for (file, seed) in [("facial.csv", 3), ("alex_rom_3.csv", 1)] {
        let Some(p) = real::performance(file, seed) else { return };
        cases.push((file.to_string(), p.played.take));
    }
    for (what, take) in cases {
        let s = orthoblend::layout::suggest::suggest(std::slice::from_ref(&take), &Default::default()).unwrap();
        let names: Vec<&str> = s.layout.regions.iter().map(|r| r.name.as_str()).collect();
        eprintln!("{what}: {names:?}");
        for r in &s.layout.regions {
            let share = |prefixes: &[&str]| {
                r.markers.iter().filter(|m| prefixes.iter().any(|p| m.starts_with(p))).count() * 2 > r.markers.len()
            };
            if share(&["LBRW", "LEYE", "LCHK"]) {
                assert!(r.name.starts_with("left_"), "{what}: {} of {:?}", r.name, r.markers);
            }
            if share(&["RBRW", "REYE", "RCHK"]) {
                assert!(r.name.starts_with("right_"), "{what}: {} of {:?}", r.name, r.markers);
            }
            // The ICT layout's JAW markers start just under the lower lip: only the sample's are
            // all on the jaw.
            if share(&["JAW"]) && what == "the sample" {
                assert!(r.name.contains("jaw"), "{what}: {} of {:?}", r.name, r.markers);
            }
            if share(&["FH"]) {
                assert!(
                    r.name.contains("forehead") || r.name.contains("eyebrow"),
                    "{what}: {} of {:?}",
                    r.name,
                    r.markers
                );
            }
        }
        let nodes: Vec<&str> = s.layout.nodes.iter().map(|n| n.name.as_str()).collect();
        assert!(nodes.iter().all(|n| ["upper_face", "lower_face", "face"].contains(n)), "{what}: {nodes:?}");
        // A left region's mirror image is the right one of the same part, and the other way.
        let mirrors = &s.named.as_ref().unwrap().mirrors;
        for (i, name) in names.iter().enumerate() {
            let twin = name.strip_prefix("left_").map(|p| format!("right_{p}"));
            let twin = twin.or_else(|| name.strip_prefix("right_").map(|p| format!("left_{p}")));
            if let Some(j) = twin.and_then(|t| names.iter().position(|n| *n == t)) {
                assert_eq!(mirrors[i].map(|m| m.0), Some(j), "{what}: {name}'s mirror image");
            }
        }
    }
}
