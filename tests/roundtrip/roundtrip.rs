//! Every writer round-trips through its reader: write then read gives the same take, gaps
//! included; and the real TRC and CSV exports of `../shared` read as their headers say.

use crate::common;

use orthoblend::mocap::{self, Format, ReadOptions, Take, Units};
use proptest::prelude::*;

fn arb_take() -> impl Strategy<Value = Take> {
    (
        1usize..6,
        2usize..40,
        prop::sample::select(vec![Units::Millimeters, Units::Centimeters, Units::Meters]),
        1u32..500,
    )
        .prop_flat_map(|(markers, frames, units, first)| {
            let n = markers * frames;
            (
                prop::collection::vec(-5000.0f32..5000.0, n * 3),
                prop::collection::vec(prop::bool::weighted(0.85), n),
                prop::sample::select(vec![24.0, 59.94, 100.0, 120.0, 240.0, 60.003288269]),
                Just((markers, frames, units, first)),
            )
        })
        .prop_map(|(positions, valid, rate, (markers, frames, units, first))| {
            let mut t = Take {
                labels: (0..markers).map(|i| format!("M_{i}")).collect(),
                rate,
                units,
                first_frame: first,
                frames,
                positions,
                valid,
            };
            t.normalize_gaps();
            // An exact (0, 0, 0) reads as a gap in C3D; keep the generator clear of it.
            for (p, v) in t.positions.chunks_exact_mut(3).zip(&t.valid) {
                if *v && p.iter().all(|c| *c == 0.0) {
                    p[0] = 1.0;
                }
            }
            t
        })
}

fn roundtrip(t: &Take, format: Format) -> Take {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("take.bin");
    mocap::write(&path, t, Some(format)).unwrap();
    mocap::read(&path, &ReadOptions { format: Some(format), ..Default::default() }).unwrap().take
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn c3d_roundtrips(t in arb_take()) {
        // C3D stores the rate as f32.
        let expect = Take { rate: t.rate as f32 as f64, ..t.clone() };
        prop_assert_eq!(roundtrip(&t, Format::C3d), expect);
    }

    #[test]
    fn trc_roundtrips(t in arb_take()) {
        prop_assert_eq!(roundtrip(&t, Format::Trc), t);
    }

    #[test]
    fn csv_roundtrips_in_millimetres(t in arb_take()) {
        // CSV has no unit field: the writer converts to mm, the reader assumes mm.
        let mut mm = t.clone();
        mm.convert_units(Units::Millimeters);
        let back = roundtrip(&t, Format::Csv);
        prop_assert_eq!(&back.valid, &mm.valid);
        prop_assert_eq!(&back.positions, &mm.positions);
        prop_assert_eq!(&back.labels, &mm.labels);
        prop_assert_eq!(back.first_frame, mm.first_frame);
        prop_assert!((back.rate - t.rate).abs() <= 1e-9 * t.rate, "rate {} vs {}", back.rate, t.rate);
    }
}

#[test]
fn common_rates_read_back_exactly_from_csv() {
    for rate in [24.0, 30.0, 60.0, 100.0, 120.0, 240.0, 1000.0] {
        let mut t = Take::empty(vec!["A".into()], rate, Units::Millimeters, 300);
        t.valid.iter_mut().for_each(|v| *v = true);
        t.positions.iter_mut().for_each(|p| *p = 1.0);
        assert_eq!(roundtrip(&t, Format::Csv).rate, rate);
    }
}

#[test]
fn real_trc_export_reads() {
    let Some(path) = common::shared("data/trc/pyomeca/markers.trc") else { return };
    let loaded = mocap::read(&path, &ReadOptions::default()).unwrap();
    let t = &loaded.take;
    assert_eq!((t.markers(), t.rate, t.units), (51, 100.0, Units::Millimeters));
    assert_eq!(t.labels[0], "ASISl");
    // The header claims 652 frames; the file (a test extract) holds 93, and the reader says so.
    assert_eq!(t.frames, 93);
    assert!(loaded.warnings.iter().any(|w| w.contains("652")), "{:?}", loaded.warnings);
    assert_eq!(t.position(0, 0), [733.7041, 80.9832, 191.8668]);
    // Through our writer and back.
    assert_eq!(&roundtrip(t, Format::Trc), t);
}

#[test]
fn real_vicon_nexus_csv_reads_with_and_without_its_header() {
    let Some(dir) = common::shared("data/csv/vicon-nexus-pyomeca") else { return };
    let full = mocap::read(&dir.join("markers.csv"), &ReadOptions::default()).unwrap().take;
    assert_eq!((full.rate, full.units, full.frames), (100.0, Units::Millimeters, 580));
    assert_eq!(full.markers(), 51);
    assert_eq!(full.labels[0], "boite:gauche_ext");
    assert_eq!(full.position(0, 0), [44.1628, -276.862, 675.697]);
    assert!(full.gap_count() > 0, "empty cells are gaps");

    let no_header = dir.join("markers_without_header.csv");
    let e = mocap::read(&no_header, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("--rate"), "{e}");
    let bare = mocap::read(&no_header, &ReadOptions { rate: Some(100.0), ..Default::default() }).unwrap().take;
    assert_eq!(bare.frames, full.frames);
    assert_eq!(bare.positions, full.positions);
    assert_eq!(bare.valid, full.valid);
}

#[test]
fn the_model_travels_in_binary_exactly_and_a_dropped_copy_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("face.glb");
    common::build_sample(&glb, &[]);
    let bytes = std::fs::read(&glb).unwrap();
    let json_chunk = u32::from_le_bytes(bytes[12..16].try_into().unwrap());
    assert!(json_chunk <= 100_000, "the JSON chunk is {json_chunk} bytes");
    // Every bit of the model comes back.
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    let asset = orthoblend::build::build(take, &mesh, &layout, &Default::default()).unwrap().asset;
    let read = orthoblend::gltf::read_model(&glb).unwrap();
    assert_eq!(serde_json::to_value(&read).unwrap(), serde_json::to_value(&asset.model).unwrap());
    // A file whose model arrays no longer match their checksum (a tool rewrote the data) is
    // refused with the way out, never read as another model.
    let (mut json, bin) = common::glb_parts(&bytes);
    json["extras"]["orthoblend"]["data"]["fnv1a"] = serde_json::json!("0000000000000000");
    let broken = dir.path().join("broken.glb");
    std::fs::write(&broken, common::glb(&json, &bin)).unwrap();
    let e = orthoblend::gltf::read_model(&broken).unwrap_err().to_string();
    assert!(e.contains("orthoblend.model") && e.contains("--model"), "{e}");
    // With --model the file still reconstructs.
    let imported = orthoblend::gltf::import_with_model(&broken, None, Some(read)).unwrap();
    assert_eq!(imported.names.len(), 30);
}
