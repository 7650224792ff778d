//! `diff` and our accessor reader on the Khronos morph-target samples and a Blender re-export
//! (`../shared/data/gltf`), files we did not write.

use crate::common;

use orthoblend::roundtrip::diff::diff;

#[test]
fn embedded_and_external_buffers_mean_the_same() {
    let Some(dir) = common::shared("data/gltf/SimpleMorph") else { return };
    let r = diff(&dir.join("glTF/SimpleMorph.gltf"), &dir.join("glTF-Embedded/SimpleMorph.gltf"), 0.0).unwrap();
    assert!(r.equal, "{:#?}", r.differences);
    assert_eq!(r.compared["morph targets"], 2);
}

#[test]
fn a_blender_reexport_differs_by_its_renamed_mesh_and_resampled_weights() {
    let Some(dir) = common::shared("data/gltf") else { return };
    let (a, b) =
        (dir.join("MorphStressTest/glTF/MorphStressTest.gltf"), dir.join("blender-reexport/MorphStressTest.gltf"));
    let r = diff(&a, &b, 1e-4).unwrap();
    assert!(!r.equal);
    let whats: Vec<&str> = r.differences.iter().map(|d| d.what.as_str()).collect();
    assert!(whats.contains(&"mesh 'Cube'") && whats.contains(&"mesh 'Cube.001'"), "{whats:?}");
    // Blender re-keys the three animations; the curves stay within 0.008 of the originals.
    assert_eq!(r.compared["animations"], 3);
    let worst =
        r.differences.iter().filter(|d| d.what.contains(".weights")).filter_map(|d| d.amount).fold(0.0, f64::max);
    assert!(worst > 1e-4 && worst < 0.01, "{worst}");
    let loose = diff(&a, &b, 0.01).unwrap();
    assert!(loose.differences.iter().all(|d| !d.what.contains(".weights")), "{:#?}", loose.differences);
}

#[test]
fn every_sample_equals_itself_and_reads_its_targets() {
    let Some(dir) = common::shared("data/gltf") else { return };
    for (file, targets) in [
        ("AnimatedMorphCube/glTF/AnimatedMorphCube.gltf", vec!["thin", "angle"]),
        ("AnimatedMorphSphere/glTF/AnimatedMorphSphere.gltf", vec![]),
        ("MorphPrimitivesTest/glTF/MorphPrimitivesTest.gltf", vec![]),
        ("MorphStressTest/glTF/MorphStressTest.gltf", vec![]),
    ] {
        let path = dir.join(file);
        let r = diff(&path, &path, 0.0).unwrap();
        assert!(r.equal, "{file}: {:#?}", r.differences);
        if !targets.is_empty() {
            // Without extras.targetNames, the targets' accessor names name them.
            let src = orthoblend::gltf::Source::open(&path).unwrap();
            let mesh = src.doc.meshes().next().unwrap();
            assert_eq!(src.target_names(&mesh), targets, "{file}");
        }
    }
}
