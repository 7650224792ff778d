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

/// In `S07-001` the forehead never moves: its markers stay with the skull within the noise, so
/// the one take cannot tell them from it. They join the head markers, which are all there.
#[test]
fn a_forehead_that_never_moves_joins_the_head_set_of_its_take() {
    let Some(p) = real::performance("S07-001.csv", 1) else { return };
    let (labels, head) = head_of(&p.played.take);
    assert!(["HEAD1", "HEAD2", "HEAD3", "HEAD4"].iter().all(|h| labels.iter().any(|l| l == h)), "{labels:?}");
    assert!(labels.iter().all(|l| l.starts_with("HEAD") || l.starts_with("FH")), "{labels:?}: {head:?}");
}
