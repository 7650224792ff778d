//! The orthogonal blendshape model on the sample: orthogonality, exact reconstruction, truncation
//! error, gaps, propagation with constraints, and the model as data.

use crate::common;

use orthoblend::layout::{Components, Layout};
use orthoblend::mocap::{self, stabilize, Take};
use orthoblend::model::{self, Estimator, Model};

fn sample() -> (Take, Layout) {
    let dir = common::root().join("samples");
    let layout = Layout::read(&dir.join("layout.toml")).unwrap();
    let mut take = mocap::read(&dir.join("take.c3d"), &Default::default()).unwrap().take;
    let markers = layout.resolve(&take).unwrap().stabilize;
    stabilize::stabilize(&mut take, &markers).unwrap();
    (take, layout)
}

/// The frames of `take` where every modelled marker is valid.
fn complete_frames(take: &Take, model: &Model) -> Take {
    let idx = model.marker_indices(take).unwrap();
    let keep: Vec<usize> = (0..take.frames).filter(|&f| idx.iter().all(|&k| take.is_valid(f, k))).collect();
    take.select_frames(&keep)
}

#[test]
fn blendshapes_are_orthogonal_and_named() {
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    assert!(m.orthogonality_error() < 1e-9, "{}", m.orthogonality_error());
    let names = m.blendshape_names();
    assert_eq!(names.len(), 30);
    assert_eq!(names[0], "forehead_1");
    assert_eq!(names[29], "jaw_3");
    // Blendshape displacements of different regions touch disjoint markers; within a region they
    // are orthogonal with lengths sigma.
    let d = m.dims();
    let b = m.blendshapes();
    for a in 0..30 {
        for c in 0..a {
            let dot: f64 = (0..d).map(|i| b[a * d + i] * b[c * d + i]).sum();
            assert!(dot.abs() < 1e-6, "{} . {} = {dot}", names[a], names[c]);
        }
    }
}

#[test]
fn reconstruction_from_weights_is_the_pca_reconstruction() {
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    let t = complete_frames(&take, &m);
    let p = m.project(&t).unwrap();
    assert_eq!((p.filled_samples, p.partial_fits), (0, 0));
    let idx = m.marker_indices(&t).unwrap();
    let mut worst = 0.0f64;
    for f in (0..t.frames).step_by(5) {
        let w: Vec<f64> = p.weights.frame(f).iter().map(|&v| v as f64).collect();
        let from_weights = m.shape(&w);
        // PCA reconstruction, directly: mean + B B^T (x - mean), region by region.
        for (i, r) in m.regions.iter().enumerate() {
            let x: Vec<f64> =
                (0..r.dims()).map(|c| t.position(f, idx[(m.offsets[i] + c) / 3])[c % 3] as f64 - r.mean[c]).collect();
            for c in 0..r.dims() {
                let direct: f64 = r.mean[c]
                    + (0..r.components())
                        .map(|j| r.vector(j)[c] * r.vector(j).iter().zip(&x).map(|(b, v)| b * v).sum::<f64>())
                        .sum::<f64>();
                worst = worst.max((direct - from_weights[m.offsets[i] + c]).abs());
            }
        }
    }
    assert!(worst < 1e-5, "reconstruction from weights is {worst} from the PCA reconstruction");
}

#[test]
fn truncation_error_matches_the_dropped_eigenvalues() {
    let (take, layout) = sample();
    let probe = Model::fit(&take, &layout, None).unwrap();
    let t = complete_frames(&take, &probe);
    let m = Model::fit(&t, &layout, None).unwrap();
    let p = m.project(&t).unwrap();
    let e = m.truncation_error(&t, &p.weights).unwrap();
    for (i, r) in m.regions.iter().enumerate() {
        let rel = (e.regions[i] - e.predicted[i]).abs() / e.predicted[i];
        assert!(rel < 1e-6, "{}: measured {} predicted {}", r.name, e.regions[i], e.predicted[i]);
    }
}

#[test]
fn analyze_says_how_much_of_a_nodes_variance_was_not_positive() {
    // Node covariances come from pairwise-complete blocks: with the sample's gaps (a cheek hidden
    // on head turns) they are not positive semi-definite, and the report says by how much; on
    // the complete frames alone they are, up to rounding.
    let (take, layout) = sample();
    let (_, gappy) = model::analyze(take.clone(), &layout).unwrap();
    let probe = Model::fit(&take, &layout, None).unwrap();
    let (_, complete) = model::analyze(complete_frames(&take, &probe), &layout).unwrap();
    let share = |a: &model::Analysis| a.nodes.iter().map(|n| n.clamped.unwrap()).fold(0.0f64, f64::max);
    assert!(share(&gappy) > 1e-4, "{}", share(&gappy));
    assert!(share(&complete) < 1e-9, "{}", share(&complete));
    assert!(gappy.regions.iter().all(|r| r.clamped.is_none()));
}

#[test]
fn the_error_measured_while_projecting_is_the_error_of_the_weights() {
    // On the sample take with its gaps, partial fits and all.
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    let p = m.project(&take).unwrap();
    assert!(p.partial_fits > 0);
    let (during, after) = (p.region_rmse(), m.truncation_error(&take, &p.weights).unwrap());
    for (a, b) in during.iter().zip(&after.regions) {
        assert!((a - b).abs() <= 1e-5 * b.max(1e-3), "{a} while projecting, {b} from the weights");
    }
}

#[test]
fn gaps_are_filled_with_the_most_likely_weights() {
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    let idx = m.marker_indices(&take).unwrap();
    let gaps = (0..take.frames).map(|f| idx.iter().filter(|&&k| !take.is_valid(f, k)).count()).sum::<usize>();
    let p = m.project(&take).unwrap();
    assert_eq!(p.filled_samples, gaps);
    assert!(p.partial_fits > 0);
    // Hide two jaw markers in complete frames: the partial fit predicts them within a millimetre
    // or two, far better than the mean shape does.
    let mut t = complete_frames(&take, &m);
    let full = t.clone();
    let hidden = [t.marker("JAW3").unwrap(), t.marker("JAW8").unwrap()];
    let markers = t.markers();
    for f in 0..t.frames {
        for &k in &hidden {
            t.valid[f * markers + k] = false;
        }
    }
    t.normalize_gaps();
    let rec = m.reconstruct(&m.project(&t).unwrap().weights).unwrap();
    let mean = m.shape(&vec![0.0; 30]);
    let (mut fit_sq, mut mean_sq) = (0.0f64, 0.0f64);
    for f in 0..t.frames {
        for &k in &hidden {
            let j = m.markers.iter().position(|l| *l == t.labels[k]).unwrap();
            let truth = full.position(f, k);
            let got = rec.position(f, j);
            for a in 0..3 {
                fit_sq += ((got[a] - truth[a]) as f64).powi(2);
                mean_sq += (mean[j * 3 + a] - truth[a] as f64).powi(2);
            }
        }
    }
    let (fit, at_mean) = ((fit_sq / t.frames as f64 / 2.0).sqrt(), (mean_sq / t.frames as f64 / 2.0).sqrt());
    assert!(fit < 2.0 && fit < 0.2 * at_mean, "hidden markers: {fit} mm from the truth, mean shape {at_mean} mm");
}

#[test]
fn constrained_regions_do_not_move_and_zero_edits_change_nothing() {
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    let p = m.project(&take).unwrap();
    let before: Vec<f64> = p.weights.frame(300).iter().map(|&v| v as f64).collect();
    let jaw = m.region("jaw").unwrap();
    let wo = m.weight_offsets();
    let mut after = before.clone();
    after[wo[jaw]] += 1.5;
    let x0 = m.shape(&before);
    for estimator in [Estimator::Projection, Estimator::Conditional] {
        let none = vec![false; 10];
        assert_eq!(m.propagate(&before, &before, &none, estimator.into(), 1e-9).unwrap(), before, "zero edit");
        // Lock the lips: their markers stay put to 1e-9.
        let mut locked = none.clone();
        for name in ["upper_lip", "lower_lip"] {
            locked[m.region(name).unwrap()] = true;
        }
        let w = m.propagate(&before, &after, &locked, estimator.into(), 1e-9).unwrap();
        let x = m.shape(&w);
        for name in ["upper_lip", "lower_lip"] {
            let i = m.region(name).unwrap();
            for c in m.offsets[i]..m.offsets[i + 1] {
                assert!((x[c] - x0[c]).abs() < 1e-9, "{name} moved by {}", x[c] - x0[c]);
            }
        }
        // The edit itself sticks.
        assert_eq!(&w[wo[jaw]..wo[jaw + 1]], &after[wo[jaw]..wo[jaw + 1]]);
        // With everything else locked, nothing else changes.
        let mut all = vec![true; 10];
        all[jaw] = false;
        let w = m.propagate(&before, &after, &all, estimator.into(), 1e-9).unwrap();
        let x = m.shape(&w);
        for i in (0..10).filter(|&i| i != jaw) {
            for c in m.offsets[i]..m.offsets[i + 1] {
                assert!((x[c] - x0[c]).abs() < 1e-9);
            }
        }
        // Unlocked, the rest of the face follows the jaw.
        let w = m.propagate(&before, &after, &none, estimator.into(), 1e-9).unwrap();
        let lower_lip = m.region("lower_lip").unwrap();
        let moved: f64 = (m.offsets[lower_lip]..m.offsets[lower_lip + 1]).map(|c| (m.shape(&w)[c] - x0[c]).abs()).sum();
        assert!(moved > 1.0, "{estimator:?}: the lower lip moved only {moved} mm in all");
    }
}

#[test]
fn a_range_of_frames_propagates_as_each_frame_alone() {
    // Frames edited alike share each node's factored system; frames edited otherwise, or with
    // another shrinkage, must not be given it.
    let (take, layout) = sample();
    let m = Model::fit(&take, &layout, None).unwrap();
    let p = m.project(&take).unwrap();
    let n = p.weights.names.len();
    let wo = m.weight_offsets();
    let (jaw, brow) = (m.region("jaw").unwrap(), m.region("left_eyebrow").unwrap());
    let frames: Vec<usize> = (200..260).collect();
    let before: Vec<f64> = frames.iter().flat_map(|&f| p.weights.frame(f).iter().map(|&v| v as f64)).collect();
    let mut after = before.clone();
    for (i, frame) in after.chunks_exact_mut(n).enumerate() {
        // Two runs of jaw edits with a run of brow edits and an unedited frame between them.
        let region = if (20..30).contains(&i) { brow } else { jaw };
        if i != 40 {
            frame[wo[region]] += 0.5 + 0.02 * i as f64;
        }
    }
    let mut locked = vec![false; m.regions.len()];
    locked[m.region("upper_lip").unwrap()] = true;
    for how in [
        model::Estimate::from(Estimator::Conditional),
        model::Estimate { estimator: Estimator::Conditional, shrinkage: Some(0.3) },
        model::Estimate::from(Estimator::Projection),
    ] {
        let mut range = after.clone();
        let edited = m.propagate_frames(&before, &mut range, &locked, how, 1e-9).unwrap();
        assert_eq!(edited.iter().filter(|e| e.iter().any(|&x| x)).count(), frames.len() - 1);
        for (i, (b, a)) in before.chunks_exact(n).zip(after.chunks_exact(n)).enumerate() {
            let alone = if i == 40 { a.to_vec() } else { m.propagate(b, a, &locked, how, 1e-9).unwrap() };
            assert!(range[i * n..(i + 1) * n] == alone[..], "{how:?}: frame {i} of the range differs from it alone");
        }
    }
}

#[test]
fn propagation_brings_held_out_faces_closer_to_the_truth() {
    let (take, layout) = sample();
    let check = model::propagation_check(&take, &layout, 0.8, 240).unwrap();
    assert_eq!(check.train_frames, 960);
    for r in &check.regions {
        // The paper's estimator helps for every edited region, if only a little.
        assert!(r.projection < r.without, "{}: projection {} vs without {}", r.region, r.projection, r.without);
        assert!(r.projection.min(r.conditional) < r.without);
    }
    let mean = |f: fn(&model::RegionCheck) -> f64| check.regions.iter().map(f).sum::<f64>() / 10.0;
    // The conditional estimator helps much more on the lower face, where regions move together.
    assert_eq!(check.better, Estimator::Conditional);
    assert!(mean(|r| r.conditional) < 0.8 * mean(|r| r.without));
}

#[test]
fn shrinkage_weakens_what_an_edit_says_of_the_other_regions() {
    let (take, layout) = sample();
    let mut m = Model::fit(&take, &layout, None).unwrap();
    let n = m.blendshape_names().len();
    let jaw = m.blendshape_names().iter().position(|b| b == "jaw_1").unwrap();
    let (zeros, free) = (vec![0.0; n], vec![false; m.regions.len()]);
    let mut after = zeros.clone();
    after[jaw] = 1.0;
    let jaw_region = m.region("jaw").unwrap();
    let own = (m.offsets[jaw_region], m.offsets[jaw_region + 1]);
    let x0 = m.shape(&after);
    // How far the markers outside the jaw move at each shrinkage.
    let moved = |m: &Model, shrinkage: Option<f64>| {
        let how = model::Estimate { estimator: Estimator::Conditional, shrinkage };
        let x = m.shape(&m.propagate(&zeros, &after, &free, how, 0.0).unwrap());
        let outside = (0..x.len()).filter(|c| !(own.0..own.1).contains(c));
        outside.map(|c| (x[c] - x0[c]).powi(2)).sum::<f64>().sqrt()
    };
    let by: Vec<f64> = [0.0, 0.1, 0.3, 0.7, 1.0].iter().map(|&s| moved(&m, Some(s))).collect();
    assert!(by[0] > 1.0, "the jaw edit moved the rest only {} mm unshrunk", by[0]);
    assert!(by.windows(2).all(|w| w[1] < w[0]), "more shrinkage moved the rest more: {by:?}");
    assert!(by[4] < 1e-6 * by[0], "at 1 the rest should stay: {by:?}");
    // No shrinkage given is the model's own.
    assert_eq!(moved(&m, None), by[0]);
    m.shrinkage = 0.3;
    assert_eq!(moved(&m, None), by[2]);
}

#[test]
fn a_short_capture_wants_shrinkage_where_a_long_one_does_not() {
    let (take, layout) = sample();
    // Trained on 1.25 s, the conditional estimator's correlations are partly noise: shrinking
    // them comes nearer the truth on the take's later frames. Trained on 8 s, they hold there.
    let short = Model::fit(&take, &layout, Some(0..150)).unwrap();
    let check = model::held_out_check(&short, &take, 960, 240).unwrap();
    let c = &check.shrinkage;
    assert!(c.best > 0.0, "{c:?}");
    let at = |s: f64| c.rmse[c.tried.iter().position(|&t| t == s).unwrap()];
    assert!(at(c.best) < 0.9 * at(0.0), "{c:?}");
    let long = Model::fit(&take, &layout, Some(0..960)).unwrap();
    let check = model::held_out_check(&long, &take, 960, 240).unwrap();
    assert!(check.shrinkage.best < 0.05, "{:?}", check.shrinkage);
    let choice = model::choose_shrinkage(&long, &take, 960).unwrap();
    assert_eq!(choice, check.shrinkage, "a build's choice is analyze's");
}

#[test]
fn leakage_says_how_far_an_edit_of_each_blendshape_moves_the_other_regions() {
    let (take, layout) = sample();
    let check = model::propagation_check(&take, &layout, 0.8, 60).unwrap();
    let m = Model::fit(&take, &layout, Some(0..960)).unwrap();
    assert_eq!(check.leaks.len(), m.blendshape_names().len(), "one line per blendshape");
    for l in &check.leaks {
        let region = l.blendshape.rsplit_once('_').unwrap().0;
        assert!(l.own_motion > 0.0, "{}: +1 sigma moves nothing", l.blendshape);
        for moved in [&l.projection, &l.conditional] {
            assert!(moved.largest_motion.is_finite() && moved.largest.is_finite(), "{l:?}");
            assert!(
                !moved.at.starts_with(&format!("{region}_")),
                "{}: its own region counted: {moved:?}",
                l.blendshape
            );
        }
        // Projection keeps an edit near its region: the other regions move less than it.
        assert!(l.projection.largest_motion < l.own_motion, "{l:?}");
    }
    // The conditional estimator carries a jaw edit to the lips, where the capture moves with it.
    let jaw = check.leaks.iter().find(|l| l.blendshape == "jaw_1").unwrap();
    assert!(jaw.conditional.marker.starts_with("LLIP"), "{jaw:?}");
}

#[test]
fn the_model_is_plain_data_and_fits_deterministically() {
    let (take, layout) = sample();
    let (m, _) = model::analyze(take.clone(), &layout).unwrap();
    let json = serde_json::to_string(&m).unwrap();
    let back: Model = serde_json::from_str(&json).unwrap();
    assert_eq!(back.regions, m.regions);
    assert_eq!(back.nodes, m.nodes);
    assert_eq!(back.stabilization, m.stabilization);
    let again = Model::fit(&take, &layout, None).unwrap();
    let once = Model::fit(&take, &layout, None).unwrap();
    assert!(again.regions == once.regions && again.nodes == once.nodes, "same input, same model, bit for bit");
}

#[test]
fn one_region_is_global_pca_and_its_gap_fits_solve_the_same_system() {
    // Every face marker in one region, nearly every component kept: the gap fits then take the
    // low-rank path, which must give the partial fit's own answer.
    let (take, layout) = sample();
    let markers: Vec<String> = layout.regions.iter().flat_map(|r| r.markers.clone()).collect();
    let mut global = layout.clone();
    global.regions = vec![orthoblend::layout::Region {
        name: "face".into(),
        markers,
        components: Components::Variance(0.999999999),
    }];
    global.nodes.clear();
    let m = Model::fit(&take, &global, None).unwrap();
    let r = &m.regions[0];
    assert!(r.components() > 100, "{} components", r.components());
    let p = m.project(&take).unwrap();
    assert!(p.partial_fits > 0);
    let idx = m.marker_indices(&take).unwrap();
    let mut checked = 0;
    for f in (0..take.frames).filter(|&f| idx.iter().any(|&k| !take.is_valid(f, k))).take(40) {
        let (mut known, mut x) = (Vec::new(), Vec::new());
        for (j, &k) in idx.iter().enumerate().filter(|(_, &k)| take.is_valid(f, k)) {
            for (a, &v) in take.position(f, k).iter().enumerate() {
                known.push(j * 3 + a);
                x.push(v as f64 - r.mean[j * 3 + a]);
            }
        }
        let Some(c) = r.fit_partial(&known, &x) else { continue };
        for (j, (&c, s)) in c.iter().zip(&r.sigmas).enumerate() {
            let got = p.weights.values[f * r.components() + j] as f64;
            assert!((got - c / s).abs() < 1e-4 * (1.0 + (c / s).abs()), "frame {f} component {j}: {got} vs {}", c / s);
        }
        checked += 1;
    }
    assert!(checked > 10, "{checked} partial frames compared");
}

#[test]
fn nodes_over_the_same_regions_share_one_decomposition_and_keep_their_own_components() {
    // A chain of single-child nodes: each covers every region, so all of them are the same PCA
    // (decomposed once), truncated to their own component counts.
    let (take, layout) = sample();
    let top = layout.nodes.last().unwrap().name.clone();
    let mut chain = layout.clone();
    for (i, k) in [(0, 4), (1, 6), (2, 4)] {
        chain.nodes.push(orthoblend::layout::Node {
            name: format!("again_{i}"),
            children: vec![if i == 0 { top.clone() } else { format!("again_{}", i - 1) }],
            components: Components::Count(k),
        });
    }
    // And a node over one region is that region's space.
    chain.nodes.push(orthoblend::layout::Node {
        name: "just_jaw".into(),
        children: vec!["jaw".into()],
        components: Components::Count(3),
    });
    let m = Model::fit(&take, &chain, None).unwrap();
    let plain = Model::fit(&take, &layout, None).unwrap();
    assert_eq!(m.regions, plain.regions, "extra nodes change no region");
    let node = |name: &str| m.nodes.iter().find(|n| n.space.name == name).unwrap();
    let full = &m.nodes[layout.nodes.len() - 1].space;
    for (name, k) in [("again_0", 4), ("again_1", 6), ("again_2", 4)] {
        let s = &node(name).space;
        assert_eq!((s.components(), &s.eigenvalues, &s.regions), (k, &full.eigenvalues, &full.regions));
        let d = s.mean.len();
        assert_eq!(
            s.basis[..],
            plain.nodes[layout.nodes.len() - 1].space.basis[..d * s.components().min(full.components())]
        );
    }
    let jaw = m.regions.iter().find(|r| r.name == "jaw").unwrap();
    let just = &node("just_jaw").space;
    assert_eq!((&just.eigenvalues, &just.basis, &just.mean), (&jaw.eigenvalues, &jaw.basis, &jaw.mean));
}
