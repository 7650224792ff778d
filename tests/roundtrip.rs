//! Every writer round-trips through its reader: write then read gives the same take, gaps
//! included; and the real TRC and CSV exports of `../shared` read as their headers say.

mod common;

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
