//! Every real C3D file of `../shared/data/c3d` (102 files, 20 vendors, Intel, DEC and MIPS)
//! against what two independent readers (py-c3d 0.6.0 and ezc3d 1.7.2) saw in it.

use crate::common;

use orthoblend::mocap::{c3d, Take};
use serde_json::Value;
use std::path::Path;

/// Files the two reference readers disagree on, the reader we follow, and why.
const DISAGREE: &[(&str, &str, &str)] = &[
    (
        "c3d-org/sample_28/",
        "pyc3d",
        "ezc3d misreads these BTS files (no ANALOG:RATE): its coordinate sums differ between \
         dynamic.C3D and type1.C3D, the corrected copy of the same data; ours and py-c3d's agree",
    ),
    (
        "c3d-org/sample_30/",
        "ezc3d",
        "py-c3d casts the float residual 1.7e38 (the int16 words 0x7f00 0x7f00 written into a float \
         slot) to int32, which overflows negative and marks every sample invalid",
    ),
];

/// Files only one reference reader read, where we read more than it did, and why.
const READ_MORE: &[(&str, &str)] = &[(
    "c3d-org/sample_20/phasespace_sample.c3d",
    "no parameter section describes the points: ezc3d reads none, we read the header's 40 points",
)];

#[derive(Debug)]
struct Seen {
    frames: u64,
    points: u64,
    labels: Vec<String>,
    gaps: u64,
    sum: f64,
}

fn seen(v: &Value) -> Option<Seen> {
    if v.get("error").is_some() {
        return None;
    }
    Some(Seen {
        frames: v["frames"].as_u64()?,
        points: v["points"].as_u64()?,
        labels: v["labels"].as_array()?.iter().map(|l| l.as_str().unwrap_or("").trim().to_string()).collect(),
        // A sample at exactly (0, 0, 0) is a gap for us; the references count those apart.
        gaps: v["invalid_samples"].as_u64()? + v["zero_valid_samples"].as_u64()?,
        sum: v["abs_sum_valid"].as_f64()?,
    })
}

fn ours(t: &Take) -> Seen {
    let mut sum = 0f64;
    for (p, &v) in t.positions.chunks_exact(3).zip(&t.valid) {
        if v {
            sum += p.iter().map(|c| c.abs() as f64).sum::<f64>();
        }
    }
    Seen {
        frames: t.frames as u64,
        points: t.markers() as u64,
        labels: t.labels.clone(),
        gaps: t.gap_count() as u64,
        sum,
    }
}

fn same(a: &Seen, b: &Seen) -> Result<(), String> {
    if a.frames != b.frames || a.points != b.points {
        return Err(format!("{} frames x {} points, reference {} x {}", a.frames, a.points, b.frames, b.points));
    }
    // py-c3d lists every LABELS entry, also those past POINT:USED.
    if let Some(i) = (0..a.labels.len().min(b.labels.len())).find(|&i| a.labels[i] != b.labels[i]) {
        return Err(format!("label {} is {:?}, reference {:?}", i + 1, a.labels[i], b.labels[i]));
    }
    if a.gaps != b.gaps {
        return Err(format!("{} gap samples, reference {}", a.gaps, b.gaps));
    }
    let rel = (a.sum - b.sum).abs() / b.sum.abs().max(f64::MIN_POSITIVE);
    if !(rel <= 1e-6 || a.sum == b.sum) {
        return Err(format!("coordinate sum {} , reference {} (relative {rel:e})", a.sum, b.sum));
    }
    Ok(())
}

fn reference(dir: &Path) -> Vec<Value> {
    // Python's json writes bare NaN (first-frame coordinates of gaps); make it JSON.
    let text = std::fs::read_to_string(dir.join("reference.json")).unwrap().replace("NaN", "null");
    serde_json::from_str(&text).unwrap()
}

#[test]
fn every_real_file_reads_as_the_reference_readers_saw_it() {
    let Some(dir) = common::shared("data/c3d") else { return };
    let entries = reference(&dir);
    assert_eq!(entries.len(), 102);
    let mut failures = Vec::new();
    let mut read = 0;
    for e in &entries {
        let file = e["file"].as_str().unwrap();
        let (py, ez) = (seen(&e["pyc3d"]), seen(&e["ezc3d"]));
        let result = c3d::read(&dir.join(file));
        let got = match &result {
            Ok(r) => ours(&r.take),
            Err(err) => {
                // Refusing is allowed only where a reference reader refused too, with a message
                // that names the file and says what is wrong.
                let msg = err.to_string();
                if py.is_some() && ez.is_some() {
                    failures.push(format!("{file}: refused ({msg}) but both reference readers read it"));
                }
                assert!(msg.contains(file.rsplit('/').next().unwrap()), "{msg}");
                continue;
            }
        };
        read += 1;
        let check = match (&py, &ez) {
            (Some(p), Some(z)) => match DISAGREE.iter().find(|(prefix, _, _)| file.starts_with(prefix)) {
                Some((_, "pyc3d", _)) => same(&got, p),
                Some((_, _, _)) => same(&got, z),
                None => same(&got, p).and(same(&got, z)),
            },
            (Some(only), None) | (None, Some(only)) => match READ_MORE.iter().find(|(f, _)| *f == file) {
                Some(_) => (got.points > only.points).then_some(()).ok_or("expected to read more".into()),
                None => same(&got, only),
            },
            (None, None) => Ok(()),
        };
        if let Err(why) = check {
            failures.push(format!("{file}: {why}"));
        }
    }
    assert!(failures.is_empty(), "{} of {} files differ:\n{}", failures.len(), entries.len(), failures.join("\n"));
    assert!(read >= 100, "only {read} files read");
}

#[test]
fn mips_and_dec_files_equal_their_intel_twins() {
    let Some(dir) = common::shared("data/c3d/c3d-org") else { return };
    let load = |f: &str| c3d::read(&dir.join(f)).unwrap().take;
    for (twin, intel) in [
        ("sample_01/Eb015si.c3d", "sample_01/Eb015pi.c3d"),
        ("sample_01/Eb015sr.c3d", "sample_01/Eb015pr.c3d"),
        ("sample_02/sgi_int.c3d", "sample_02/pc_int.c3d"),
        ("sample_02/sgi_real.c3d", "sample_02/pc_real.c3d"),
    ] {
        assert_eq!(load(twin), load(intel), "{twin} differs from {intel}");
    }
    // DEC integer files hold the same integers; DEC floats the same values to f32 rounding.
    assert_eq!(load("sample_01/Eb015vi.c3d"), load("sample_01/Eb015pi.c3d"));
    let (dec, intel) = (load("sample_01/Eb015vr.c3d"), load("sample_01/Eb015pr.c3d"));
    assert_eq!(dec.valid, intel.valid);
    for (a, b) in dec.positions.iter().zip(&intel.positions) {
        assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{a} vs {b}");
    }
}
