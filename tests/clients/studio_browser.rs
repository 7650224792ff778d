//! The studio in a real browser: headless Debian Chromium driven by playwright-core
//! (`tests/clients/studio_browser.mjs`) picks a region on the face, drags a slider, locks a
//! region, propagates, drags a key, undoes and saves; here the results are checked against
//! `orthoblend edit` with the same operations, and the screenshots against the background. On a
//! rig asset it shows the rig's shapes by group, each slider over the shape's range.

use crate::common;

use std::path::Path;
use std::process::Command;

/// Debian's Chromium (`make test` installs it as root), or `None` with a notice. With
/// `ORTHOBLEND_REQUIRE_CLIENTS=1` a missing browser fails the test.
fn chromium() -> Option<std::path::PathBuf> {
    let p = std::env::var_os("CHROMIUM").map(Into::into).unwrap_or_else(|| "/usr/bin/chromium".into());
    if Path::new(&p).is_file() {
        return Some(p);
    }
    common::skip(common::Missing::Chromium, &p.display().to_string());
    None
}

/// Pixels of a viewport screenshot that are not the viewport's background.
fn drawn(png: &Path) -> (Vec<[u8; 3]>, usize) {
    let img = image::open(png).unwrap().to_rgb8();
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    // The background is the colour of the corners.
    let bg = px[0];
    let n = px.iter().filter(|p| p.iter().zip(bg).any(|(a, b)| a.abs_diff(b) > 8)).count();
    (px, n)
}

fn strings(v: &serde_json::Value) -> Vec<String> {
    v.as_array().unwrap().iter().map(|x| x.as_str().unwrap().to_string()).collect()
}

/// Splits a command line as the page writes it (words, single-quoted where they need it).
fn shell_words(line: &str) -> Vec<String> {
    let (mut words, mut word, mut quoted, mut any) = (Vec::new(), String::new(), false, false);
    for c in line.chars() {
        match c {
            '\'' => (quoted, any) = (!quoted, true),
            ' ' if !quoted => {
                if any || !word.is_empty() {
                    words.push(std::mem::take(&mut word));
                }
                any = false;
            }
            _ => word.push(c),
        }
    }
    if any || !word.is_empty() {
        words.push(word);
    }
    // The quoting of a quote ('\'') leaves a backslash between the halves.
    words.into_iter().map(|w| w.replace('\\', "")).collect()
}

/// Runs the page's `orthoblend edit` command `line` in `dir` and checks that the change to
/// `name` (edited less captured, sampled at every frame) moves by at most a quarter of its size
/// between two frames: a frame edit that blends in and out.
fn one_frame_edit_blends(dir: &Path, words: &[String], name: &str) {
    let line = words.join(" ");
    assert_eq!(words[..2], ["orthoblend", "edit"], "{line}");
    let run =
        Command::new(env!("CARGO_BIN_EXE_orthoblend")).arg("-q").args(&words[1..]).current_dir(dir).output().unwrap();
    assert!(run.status.success(), "{line}: {}", String::from_utf8_lossy(&run.stderr));
    let out = words.iter().position(|w| w == "-o").map(|i| dir.join(&words[i + 1])).unwrap();
    let (edited, captured) =
        (orthoblend::gltf::import(&out, None).unwrap(), orthoblend::gltf::import(&dir.join(&words[2]), None).unwrap());
    let j = edited.names.iter().position(|n| n == name).unwrap();
    let rate = edited.model.model.rate;
    let frames = (edited.weights.times.last().copied().unwrap() as f64 * rate).round() as usize + 1;
    let (mut a, mut b) = (vec![0.0; edited.names.len()], vec![0.0; edited.names.len()]);
    let change: Vec<f64> = (0..frames)
        .map(|f| {
            edited.weights.eval(f as f64 / rate, &mut a);
            captured.weights.eval(f as f64 / rate, &mut b);
            a[j] - b[j]
        })
        .collect();
    let size = change.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    let step = change.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
    assert!(size > 0.05 && step <= 0.25 * size, "{line}: a change of {size} steps by {step} between two frames");
}

/// Runs the browser script with `args` after the script's path; fails with its output.
fn tour(clients: &Path, browser: &Path, args: &[&std::ffi::OsStr]) {
    common::progress("headless Chromium tours the studio (a few seconds)");
    let run = Command::new("node")
        .arg(clients.join("studio_browser.mjs"))
        .args(args)
        .env("CHROMIUM", browser)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}{}", String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
}

/// The browser tour `flag` over a fresh build of the sample in a folder of its own: the folder
/// and the `NAME.json` the tour wrote there, with no error on the page. `None` (with a notice)
/// when the clients or the browser are missing.
fn sample_tour(flag: &str, name: &str) -> Option<(tempfile::TempDir, serde_json::Value)> {
    let clients = common::clients()?;
    let browser = chromium()?;
    let dir = tempfile::tempdir().unwrap();
    let face = dir.path().join("face.glb");
    common::build_sample(&face, &[]);
    let bin = std::ffi::OsStr::new(env!("CARGO_BIN_EXE_orthoblend"));
    tour(&clients, &browser, &[flag.as_ref(), bin, face.as_os_str(), dir.path().as_os_str()]);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join(format!("{name}.json"))).unwrap()).unwrap();
    assert_eq!(r["errors"].as_array().unwrap().len(), 0, "{}", r["errors"]);
    Some((dir, r))
}

#[test]
fn the_ict_head_is_drawn_picked_and_edited_in_a_real_browser() {
    let Some(clients) = common::clients() else { return };
    let Some(browser) = chromium() else { return };
    let Some(obj) = common::shared("data/meshes/ict-facekit/generic_neutral_mesh.obj") else { return };
    let mesh = orthoblend::mesh::obj::read(&obj).unwrap().mesh;
    let s = orthoblend::sample::generate(1).unwrap();
    let layout = common::layout_for(&mesh, 0..6706);
    let asset = orthoblend::build::build(s.take, &mesh, &layout, &Default::default()).unwrap().asset;
    let dir = tempfile::tempdir().unwrap();
    let face = dir.path().join("ict.glb");
    orthoblend::gltf::write(&asset, &face).unwrap();
    let bin = std::ffi::OsStr::new(env!("CARGO_BIN_EXE_orthoblend"));
    tour(&clients, &browser, &["--pick".as_ref(), "jaw".as_ref(), bin, face.as_os_str(), dir.path().as_os_str()]);
    let pick: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("pick.json")).unwrap()).unwrap();
    assert_eq!(pick["errors"].as_array().unwrap().len(), 0, "{}", pick["errors"]);
    assert_eq!(pick["picked"], "jaw", "a click on the chin picks the jaw");
    // The loading notice is gone once the face is drawn; the sliders say what + does.
    let layout = &pick["layout"];
    assert_eq!(
        (layout["loading"]["hidden"].as_bool(), layout["loading"]["role"].as_str()),
        (Some(true), Some("status"))
    );
    let what = layout["description"].as_str().unwrap_or_default();
    assert!(what.starts_with("+1σ: JAW") && what.contains(" mm down"), "jaw_1: {what}");
    let ops = pick["view"]["ops"].as_array().unwrap();
    // A click near the end of the slider's track takes jaw_1 at the shown frame to about 3.5
    // sigma, with one eased offset that the command line repeats.
    let value = pick["sliderValue"].as_f64().unwrap();
    assert!(ops.len() == 1 && ops[0]["kind"] == "offset" && value > 2.5, "{value}: {ops:?}");
    let mut words: Vec<String> = ["orthoblend", "edit", "ict.glb", "-o", "ict_edited.glb"].map(String::from).to_vec();
    words.extend(strings(&pick["view"]["command"]));
    one_frame_edit_blends(dir.path(), &words, "jaw_1");
    let (before, n) = drawn(&dir.path().join("before.png"));
    let (after, _) = drawn(&dir.path().join("after.png"));
    assert!(n > before.len() / 20, "only {n} of {} viewport pixels are not background", before.len());
    let changed =
        before.iter().zip(&after).filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 16)).count();
    assert!(changed > 200, "the jaw slider changed only {changed} pixels");
}

#[test]
fn a_rig_is_edited_by_its_own_shapes_in_a_real_browser() {
    let Some(clients) = common::clients() else { return };
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    let rigged = dir.path().join("rigged.glb");
    let mut build = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    build.args(["-q", "build", "--mocap"]).arg(samples.join("take.c3d")).arg("--rig").arg(samples.join("rig.glb"));
    build.arg("--layout").arg(samples.join("layout.toml")).arg("-o").arg(&rigged).assert().success();
    let bin = std::ffi::OsStr::new(env!("CARGO_BIN_EXE_orthoblend"));
    tour(&clients, &browser, &["--rig".as_ref(), bin, rigged.as_os_str(), dir.path().as_os_str()]);
    let pick: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("pick.json")).unwrap()).unwrap();
    assert_eq!(pick["errors"].as_array().unwrap().len(), 0, "{}", pick["errors"]);
    assert_eq!(pick["picked"], "jaw", "a click on the chin picks the jaw's shapes");
    let layout = &pick["layout"];
    assert_eq!(layout["title"], "Shapes");
    assert_eq!((layout["propagationHidden"].as_bool(), layout["locks"].as_u64()), (Some(true), Some(0)));
    let sliders: Vec<(String, f64, f64)> = layout["sliders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["name"].as_str().unwrap().into(), s["min"].as_f64().unwrap(), s["max"].as_f64().unwrap()))
        .collect();
    let names: Vec<&str> = sliders.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["jaw_left", "jaw_right", "jaw_open"], "one slider per jaw shape");
    // An offset of 5 takes jaw_open past its range: the page says how many values were put back.
    let clamped = &pick["clamped"];
    let status = clamped["status"].as_str().unwrap();
    assert!(clamped["clamped"].as_u64().is_some_and(|n| n > 0), "{clamped}");
    let said = format!("{} key values of the edit left their shape's range", clamped["clamped"]);
    assert!(status.starts_with("offset jaw") && status.contains("=5@..") && status.contains(&said), "{status}");
    assert!(sliders.iter().all(|s| (s.1, s.2) == (0.0, 1.0)), "each over the rig's range: {sliders:?}");
    // A click near the end of the track takes jaw_open at the shown frame to about 0.9, with one
    // eased offset around the frame.
    let ops = pick["view"]["ops"].as_array().unwrap();
    let spec = ops[0]["spec"].as_str().unwrap_or_default();
    assert!(
        ops.len() == 1 && ops[0]["kind"] == "offset" && spec.starts_with("jaw_open=") && spec.contains('~'),
        "{ops:?}"
    );
    let value = pick["sliderValue"].as_f64().unwrap();
    assert!((0.8..=1.0).contains(&value), "jaw_open at {value}");
    let (before, _) = drawn(&dir.path().join("before.png"));
    let (after, _) = drawn(&dir.path().join("after.png"));
    let changed =
        before.iter().zip(&after).filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 16)).count();
    assert!(changed > 200, "jaw_open changed only {changed} pixels");
}

#[test]
fn the_studio_edits_like_orthoblend_edit_in_a_real_browser() {
    let Some(clients) = common::clients() else { return };
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let face = dir.path().join("face.glb");
    common::build_sample(&face, &[]);
    // A file where the tour saves: the page must ask before replacing it.
    std::fs::write(dir.path().join("studio.glb"), b"an older save").unwrap();
    let out = dir.path().join("tour");
    std::fs::create_dir(&out).unwrap();
    tour(&clients, &browser, &[env!("CARGO_BIN_EXE_orthoblend").as_ref(), face.as_os_str(), out.as_os_str()]);
    let tour: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("tour.json")).unwrap()).unwrap();
    assert_eq!(tour["errors"].as_array().unwrap().len(), 0, "{}", tour["errors"]);

    // Clicking the face picked the jaw; the transport stepped and played.
    assert_eq!(tour["picked"], "jaw");
    assert_eq!(tour["stepped"], 603);
    assert_ne!(tour["played"], 603, "playing moved the frame");

    // The slider drag is one operation: the change it shows at the frame's key, blended in and out
    // over the page's ease on either side of it (`--offset jaw_1=D@T-E..T+E~E`).
    let ops = tour["afterSlider"]["ops"].as_array().unwrap();
    assert_eq!(ops.len(), 1, "one drag, one operation: {ops:?}");
    let t = (603.0f64 / 120.0) as f32 as f64;
    let (value, before) = (tour["sliderValue"].as_f64().unwrap(), tour["sliderBefore"].as_f64().unwrap());
    assert!(value > 1.0, "dragged to three quarters of the track: {value}");
    let ease = tour["frameEase"].as_f64().unwrap();
    assert_eq!(ease, 0.25, "the sample's default ease: eight frames at 120 Hz, at least a quarter second");
    let spec = ops[0]["spec"].as_str().unwrap().to_string();
    assert_eq!(ops[0]["kind"], "offset", "{spec}");
    let parts: Vec<f64> = spec
        .strip_prefix("jaw_1=")
        .map(|r| r.split(['@', '~']).flat_map(|x| x.split("..")).map(|x| x.parse().unwrap()).collect())
        .unwrap_or_else(|| panic!("{spec}"));
    assert!((parts[0] - (value - before)).abs() < 1e-3, "{spec}: the change is not {}", value - before);
    assert!((parts[1] - (t - ease)).abs() < 1e-4 && (parts[2] - (t + ease)).abs() < 1e-4 && parts[3] == ease, "{spec}");
    // The page's own command, run on the command line, changes jaw_1 by no more than a quarter of
    // the change between two frames.
    one_frame_edit_blends(dir.path(), &shell_words(tour["afterSliderCommand"].as_str().unwrap()), "jaw_1");

    // Locking and propagating are settings of the same operations.
    let settings = &tour["propagated"]["settings"];
    assert_eq!(settings["propagate"], true);
    assert_eq!(strings(&settings["locked"]), ["upper_lip"]);

    // The propagated weights are those of `orthoblend edit --propagate` with the same edit.
    let cli = dir.path().join("cli.glb");
    let edit = Command::new(env!("CARGO_BIN_EXE_orthoblend"))
        .args(["-q", "edit"])
        .arg(&face)
        .arg("-o")
        .arg(&cli)
        .args(["--offset", &spec, "--propagate", "--constrain", "upper_lip"])
        .output()
        .unwrap();
    assert!(edit.status.success(), "{}", String::from_utf8_lossy(&edit.stderr));
    let imported = orthoblend::gltf::import(&cli, None).unwrap();
    let names = strings(&tour["names"]);
    assert_eq!(names, imported.names);
    let page: Vec<f64> = tour["propagatedWeights"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let rate = imported.model.model.rate;
    let mut w = vec![0.0; names.len()];
    let mut worst = 0f64;
    for (f, row) in page.chunks_exact(names.len()).enumerate() {
        imported.weights.eval(f as f64 / rate, &mut w);
        for (a, b) in row.iter().zip(&w) {
            worst = worst.max((a - b).abs());
        }
    }
    assert!(worst < 1e-6, "the page's propagated weights differ from orthoblend edit by {worst} sigma");
    // The propagation moved more than the jaw_1 the slider set, and never the locked lip.
    let original = orthoblend::gltf::import(&face, None).unwrap();
    let mut o = vec![0.0; names.len()];
    original.weights.eval(t, &mut o);
    imported.weights.eval(t, &mut w);
    let moved: Vec<&String> =
        names.iter().zip(o.iter().zip(&w)).filter(|(_, (a, b))| (*a - *b).abs() > 1e-4).map(|x| x.0).collect();
    assert!(moved.len() > 1 && moved.iter().all(|n| !n.starts_with("upper_lip")), "{moved:?}");

    // The key drag added one `key` operation on jaw_2 at an existing key, and undo took it back.
    let dragged = tour["dragged"]["ops"].as_array().unwrap();
    assert_eq!(dragged.len(), 2, "{dragged:?}");
    assert_eq!(dragged[1]["kind"], "key");
    let key_spec = dragged[1]["spec"].as_str().unwrap();
    assert!(key_spec.starts_with(&format!("jaw_2@{}=", tour["keyTime"].as_f64().unwrap())), "{key_spec}");
    assert_eq!(tour["undone"]["ops"], tour["propagated"]["ops"]);
    assert_eq!(tour["undone"]["can_redo"], true);
    assert_eq!(tour["undoneWeights"], tour["propagatedWeights"], "undo restored every weight");

    // The range offset and the key deleted from the keyboard are the next two operations.
    let ranged = tour["ranged"]["ops"].as_array().unwrap();
    let range = tour["range"].as_array().unwrap();
    let (r0, r1) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    assert!(r1 > r0, "a range was selected: {r0}..{r1}");
    assert_eq!(ranged[1]["kind"], "offset");
    // The range ends are the selected frames' times (the keys' f32 times within a microsecond).
    let spec = ranged[1]["spec"].as_str().unwrap();
    let ends = spec.strip_prefix("jaw_2=0.5@").and_then(|r| r.split_once("..")).unwrap_or_else(|| panic!("{spec}"));
    // A range edit blends in and out over the page's default ease.
    let (end, ease) = ends.1.split_once('~').unwrap_or_else(|| panic!("{spec} has no ease"));
    assert_eq!(ease, "0.25", "{spec}");
    let (a, b): (f64, f64) = (ends.0.parse().unwrap(), end.parse().unwrap());
    assert!((a - r0).abs() < 1e-6 && (b - r1).abs() < 1e-6, "{spec} is not {r0}..{r1}");
    // The offset's change to jaw_2, frame by frame, blends in and out: no step between two frames
    // is more than a tenth of it, and it reaches the whole of it.
    let names = strings(&tour["names"]);
    let (j, width) = (names.iter().position(|n| n == "jaw_2").unwrap(), names.len());
    let weights = |k: &str| -> Vec<f64> {
        tour[k].as_array().unwrap().iter().skip(j).step_by(width).map(|v| v.as_f64().unwrap()).collect()
    };
    let change: Vec<f64> = weights("offsetWeights").iter().zip(weights("undoneWeights")).map(|(a, b)| a - b).collect();
    let step = change.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
    let most = change.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    assert!(step <= 0.05 && (most - 0.5).abs() < 1e-3, "the offset of 0.5 steps by {step}, reaches {most}");
    assert_eq!(ranged[2]["kind"], "delete");
    assert_eq!(ranged[2]["spec"], format!("jaw_3@{}", tour["deletedTime"].as_f64().unwrap()));
    let mut args: Vec<String> = vec!["-q".into(), "edit".into(), "face.glb".into(), "-o".into(), "cli_all.glb".into()];
    for op in ranged {
        args.push(format!("--{}", op["kind"].as_str().unwrap()));
        args.push(op["spec"].as_str().unwrap().to_string());
    }
    args.extend(["--propagate", "--constrain", "upper_lip"].map(String::from));
    let edit = Command::new(env!("CARGO_BIN_EXE_orthoblend")).args(&args).current_dir(dir.path()).output().unwrap();
    assert!(edit.status.success(), "{}", String::from_utf8_lossy(&edit.stderr));
    let cli = dir.path().join("cli_all.glb");

    // The saved asset is the command line's, by meaning and byte for byte, written after the page
    // asked to replace the older file.
    let dialogs = strings(&tour["dialogs"]);
    assert!(dialogs.len() == 1 && dialogs[0].contains("studio.glb exists"), "{dialogs:?}");
    let saved = dir.path().join("studio.glb");
    let diff = Command::new(env!("CARGO_BIN_EXE_orthoblend")).arg("diff").arg(&saved).arg(&cli).output().unwrap();
    assert_eq!(diff.status.code(), Some(0), "{}", String::from_utf8_lossy(&diff.stdout));
    assert_eq!(std::fs::read(&saved).unwrap(), std::fs::read(&cli).unwrap());

    // The face is drawn, and the slider changed the picture.
    let (before, n) = drawn(&out.join("before.png"));
    let (after, _) = drawn(&out.join("after.png"));
    assert!(n > before.len() / 20, "only {n} of {} viewport pixels are not background", before.len());
    let changed =
        before.iter().zip(&after).filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 16)).count();
    assert!(changed > 200, "the slider changed only {changed} pixels");
    let latencies: Vec<f64> = tour["latencies"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    eprintln!("studio: {} edits, slider-to-frame latencies (ms): {latencies:.1?}", latencies.len());
}

#[test]
fn the_clip_picker_opens_each_clip_once_the_edits_are_saved() {
    let Some(clients) = common::clients() else { return };
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let lib = common::two_clip_sample(dir.path());
    let bin = std::ffi::OsStr::new(env!("CARGO_BIN_EXE_orthoblend"));
    tour(&clients, &browser, &["--clips".as_ref(), bin, lib.as_os_str(), dir.path().as_os_str()]);
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("clips.json")).unwrap()).unwrap();
    assert_eq!(r["errors"].as_array().unwrap().len(), 0, "{}", r["errors"]);
    let o = &r["opened"];
    assert_eq!(
        (o["visible"].as_bool(), strings(&o["options"]), o["value"].as_str()),
        (Some(true), vec!["smile".to_string(), "talk".into()], Some("smile"))
    );
    // With the edit unsaved, the picker stays on its clip and says why.
    let refused = &r["refused"];
    assert_eq!((refused["value"].as_str(), refused["animation"].as_str()), (Some("smile"), Some("smile")));
    assert!(refused["status"].as_str().unwrap().contains("not saved"), "{refused}");
    // Saved, the next clip opens from the file saved.
    let s = &r["switched"];
    assert_eq!((s["value"].as_str(), s["animation"].as_str()), (Some("talk"), Some("talk")));
    assert!(s["file"].as_str().unwrap().contains("first.glb"), "{s}");
    assert!(dir.path().join("first.glb").is_file());
}

#[test]
fn the_keyboard_alone_selects_edits_undoes_locks_and_saves() {
    let Some((dir, r)) = sample_tour("--keys", "keys") else { return };
    // Every control reached by Tab shows where the focus is.
    for stop in ["list", "slider", "curves", "save"] {
        assert_ne!(r[stop]["outline"], "none", "{stop}: {}", r[stop]);
    }
    // Three arrow presses on one slider are one operation, one undo step; Space there does not
    // start playback.
    // Each press is a tenth of a sigma, eased around the frame.
    let ops = r["changed"]["ops"].as_array().unwrap();
    assert!(ops.len() == 1 && ops[0]["spec"].as_str().unwrap().starts_with("jaw_1=0.3@"), "{ops:?}");
    assert_eq!(r["play"], "Play");
    assert_eq!(r["undone"]["ops"].as_array().unwrap().len(), 0);
    assert_eq!(r["undoStatus"], "undone: 0 operations left", "undo says what it did");
    assert_eq!(r["locked"]["settings"]["locked"], serde_json::json!(["upper_lip"]));
    // On the curves, four Shift+ArrowRight and one Shift+ArrowLeft select three frames from the
    // playhead, and Escape clears them.
    let f0 = r["frame0"].as_f64().unwrap();
    let range: Vec<f64> = r["ranged"]["range"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(r["ranged"]["frame"].as_f64().unwrap(), f0 + 3.0, "{}", r["ranged"]);
    assert!((range[0] - f0 / 120.0).abs() < 1e-9 && (range[1] - (f0 + 3.0) / 120.0).abs() < 1e-9, "{range:?}");
    assert_eq!(r["cleared"], serde_json::Value::Null);
    // Period goes to the next key and two Up presses move it: one operation, a key of jaw_1 at
    // that frame.
    let ops = r["nudged"]["ops"].as_array().unwrap();
    let spec = ops[0]["spec"].as_str().unwrap();
    assert!(ops.len() == 1 && ops[0]["kind"] == "key" && spec.starts_with("jaw_1@"), "{ops:?}");
    assert!(r["keyFrame"].as_u64().unwrap() > 0, "the frame moved to the key");
    assert!(r["status"].as_str().unwrap().starts_with("wrote"), "{}", r["status"]);
    assert!(dir.path().join("keys.glb").is_file());
    // The legend's entries are Tab stops: Enter on jaw_3 makes it the active curve.
    assert_eq!((r["legend"]["tag"].as_str(), r["active"].as_str()), (Some("BUTTON"), Some("jaw_3")), "{r}");
    // `?` lists the keys; Escape closes the list.
    assert!(
        r["help"]["open"] == true && r["help"]["rows"].as_u64().unwrap() > 20 && r["helpClosed"] == true,
        "{}",
        r["help"]
    );
    // Saved, edited, undone: nothing unsaved, and the page says so.
    assert_eq!(
        (r["editedAfterSave"]["unsaved"].as_bool(), r["editedAfterSave"]["mark"].as_str()),
        (Some(true), Some("●"))
    );
    let back = &r["undoneToSave"];
    assert_eq!(
        (back["unsaved"].as_bool(), back["mark"].as_str(), back["title"].as_str()),
        (Some(false), Some(""), Some("orthoblend studio")),
        "{back}"
    );
    // Tab follows the page as it reads: the header, the left column top to bottom, the face and
    // its bars, the curves; every stop with a focus ring.
    // (One whole cycle, from wherever the focus was: from the header's first stop.)
    // (The document itself, between the last stop and the first, is no stop.)
    let mut order: Vec<serde_json::Value> =
        r["order"].as_array().unwrap().iter().filter(|f| f["id"] != "BODY").cloned().collect();
    let first =
        (0..order.len()).find(|&i| order[i]["zone"] == "header" && (i == 0 || order[i - 1]["zone"] != "header"));
    order.rotate_left(first.unwrap_or(0));
    let zones: Vec<&str> = order.iter().map(|f| f["zone"].as_str().unwrap()).collect();
    let mut seen: Vec<&str> = zones.clone();
    seen.dedup();
    assert_eq!(seen, ["header", "side", "view", "curves"], "{zones:?}");
    let side: Vec<f64> = order.iter().filter(|f| f["zone"] == "side").map(|f| f["top"].as_f64().unwrap()).collect();
    assert!(side.windows(2).all(|w| w[1] >= w[0] - 1.0), "the left column's stops go up: {side:?}");
    assert!(order.iter().all(|f| f["outline"] != "none"), "a stop without a focus ring: {order:?}");
    // A weight past the slider's end says so beside its value.
    let past = &r["past"];
    assert!(past["past"] == true && past["text"].as_str().unwrap().ends_with(" > 4"), "{past}");
    // The selected region's focus ring is not the selection's orange.
    let ring = &r["selectedRing"];
    assert!(ring["style"] != "none" && ring["color"] != ring["background"], "{ring}");
}

#[test]
fn the_curves_fit_their_values_label_time_and_draw_unbroken_at_any_width() {
    let Some((_dir, r)) = sample_tour("--curves", "curves") else { return };
    assert_eq!(r["widths"]["1024@2x"]["ratio"], 2.0, "the 2x screen was emulated");
    for width in ["800", "1024", "1920", "1024@2x", "played"] {
        let w = &r["widths"][width];
        let f = |k: &str| w[k].as_f64().unwrap();
        // Every value of the curves is on the axis, and the axis is not much wider than them.
        assert!(f("lo") <= f("min") && f("hi") >= f("max"), "{width}: {w}");
        assert!(f("hi") - f("lo") < 1.3 * (f("max") - f("min")).max(2.0), "{width}: the axis is loose: {w}");
        assert!(f("timeTicks") >= 3.0, "{width}: {} labelled times", w["timeTicks"]);
        assert_eq!(
            w["gaps"], 0,
            "{width}: the jaw_1 curve is broken in {} of {} columns: {}",
            w["gaps"], w["columns"], w["at"]
        );
    }
    // After playing, the playhead is drawn where the frame is and gone from where it was.
    let p = &r["widths"]["played"]["playheads"];
    assert!(p["moved"].as_f64().unwrap() > 5.0, "the playhead did not move: {p}");
    assert!(p["now"].as_f64().unwrap() > 0.9 && p["before"].as_f64().unwrap() < 0.5, "{p}");
    let reloaded = serde_json::json!({"selected": "jaw", "frame": 300, "save": "kept.glb"});
    assert_eq!(r["reloaded"], reloaded, "a reload keeps the selection, the frame and the file name");
}

#[test]
fn a_recovery_file_that_cannot_be_written_shows_a_banner_until_a_save() {
    let Some((_dir, r)) = sample_tour("--unkept", "unkept") else { return };
    assert_eq!(r["before"]["hidden"], true, "{r}");
    let edited = &r["edited"];
    assert_eq!((&edited["hidden"], &edited["role"]), (&false.into(), &"alert".into()), "{r}");
    let text = edited["text"].as_str().unwrap();
    assert!(text.contains("not being kept") && text.contains(r["kept"].as_str().unwrap()), "{text}");
    assert_eq!(r["saved"]["hidden"], true, "saved, nothing is left to keep: {r}");
}

#[test]
fn a_lost_server_is_shown_and_a_stopped_one_leaves_its_edits_to_recover() {
    let Some((dir, r)) = sample_tour("--lost", "lost") else { return };
    let kept = r["kept"].as_str().unwrap();
    assert!(Path::new(kept).is_absolute() && kept.contains("recovery"), "{kept}");
    assert_eq!(r["keptAfterEdit"], true, "the edit is kept at once");
    // Frozen (SIGSTOP): within a few seconds a banner says so, and every control that needs the
    // server is off; the transport is the page's own.
    let frozen = &r["frozen"];
    assert_eq!(frozen["banner"]["role"], "alert", "{frozen}");
    assert!(frozen["banner"]["text"].as_str().unwrap().contains(kept), "{frozen}");
    assert!(frozen["after_ms"].as_f64().unwrap() < 8000.0, "{frozen}");
    for control in ["save", "undo", "slider", "propagate", "offset"] {
        assert_eq!(frozen[control], true, "{control} is on while the server is lost: {frozen}");
    }
    assert_eq!(frozen["play"], false);
    // Woken: the banner goes, the controls come back, and the next edit reaches the server.
    let woken = &r["woken"];
    assert!(woken["banner"].is_null(), "{woken}");
    for control in ["save", "undo", "slider", "propagate", "offset"] {
        assert_eq!(woken[control], false, "{control} stays off with the server back: {woken}");
    }
    assert_eq!(r["editedAgain"]["ops"].as_array().unwrap().len(), 2);
    // Stopped (SIGINT) with the edits unsaved: said on stderr with the file, exit 1.
    let stopped = &r["stopped"];
    let said = stopped["stderr"].as_str().unwrap();
    assert!(said.contains("unsaved") && said.contains(kept), "{said}");
    assert_eq!(stopped["exit"]["code"], 1, "{stopped}");
    assert!(stopped["banner"].is_object() && stopped["save"] == true, "{stopped}");
    // Started again: the page offers the edits, and recovers them.
    let offered = &r["offered"];
    assert_eq!(
        (offered["visible"].as_bool(), offered["role"].as_str()),
        (Some(true), Some("alertdialog")),
        "{offered}"
    );
    assert!(offered["text"].as_str().unwrap().contains("2 unsaved operations"), "{offered}");
    assert_eq!((offered["focused"].as_str(), offered["save"].as_bool()), (Some("recover"), Some(true)), "{offered}");
    assert_eq!(r["recovered"]["command"], r["editedAgain"]["command"]);
    assert_eq!(r["keptAfterSave"], false, "saved, nothing is left to recover");
    let mut args: Vec<String> = ["-q", "edit", "face.glb", "-o", "cli.glb"].map(String::from).to_vec();
    args.extend(strings(&r["recovered"]["command"]));
    let run = Command::new(env!("CARGO_BIN_EXE_orthoblend")).args(&args).current_dir(dir.path()).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(
        std::fs::read(dir.path().join("recovered.glb")).unwrap(),
        std::fs::read(dir.path().join("cli.glb")).unwrap(),
        "the recovered edit saves what orthoblend edit writes"
    );
}

/// The layout tour on `face` picking `region` on the face, in `dir`: its `layout.json`.
fn layout_tour(dir: &Path, face: &Path, region: &str) -> Option<serde_json::Value> {
    let clients = common::clients()?;
    let browser = chromium()?;
    let bin = std::ffi::OsStr::new(env!("CARGO_BIN_EXE_orthoblend"));
    tour(&clients, &browser, &["--layout".as_ref(), bin, face.as_os_str(), dir.as_os_str(), region.as_ref()]);
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("layout.json")).unwrap()).unwrap();
    assert_eq!(r["errors"].as_array().unwrap().len(), 0, "{}", r["errors"]);
    Some(r)
}

/// Checks a layout tour at every window size: no sideways scrolling, nothing cut off, one row per
/// bar, the face's share of the window; the region picked on the face in the list's view, and
/// every region, slider and legend entry reached and under the pointer. `what` names the asset.
fn check_layout(r: &serde_json::Value, dir: &Path, what: &str, regions: usize, sliders: usize) {
    for (w, h) in [(800, 600), (1280, 800), (1920, 1080)] {
        let size = format!("{what} at {w}x{h}");
        let s = &r["sizes"][format!("{w}x{h}")];
        assert_eq!(s["sideways"], false, "{size}: the page scrolls sideways: {s}");
        assert_eq!(s["cut"], serde_json::json!([]), "{size}: controls cut off: {s}");
        assert_eq!(s["scrolled"], false, "{size}: the page itself scrolled: {s}");
        for bar in ["header", "transport", "tools"] {
            assert_eq!(s["rows"][bar], 1, "{size}: the {bar} takes {} rows", s["rows"][bar]);
        }
        let share = s["viewport"]["share"].as_f64().unwrap();
        assert!(share >= 0.4, "{size}: the face has {:.0}% of the window: {s}", share * 100.0);
        let reach = &s["reach"];
        let usable = |e: &serde_json::Value| e["inside"] == true && e["on"] == true;
        assert!(usable(&reach["picked"]), "{size}: the region picked on the face is out of view: {}", reach["picked"]);
        let list = reach["regions"].as_array().unwrap();
        assert_eq!(list.len(), regions, "{size}: {}", reach["regions"]);
        for (i, e) in list.iter().enumerate() {
            assert!(usable(e), "{size}: region {i} is hidden or covered: {e}");
            assert_eq!(
                e["selected"],
                e["sel"].as_str().unwrap().split('"').nth(1).unwrap(),
                "{size}: a click did not pick it"
            );
        }
        let inputs = reach["sliders"].as_array().unwrap();
        assert_eq!(inputs.len(), sliders, "{size}: {}", reach["sliders"]);
        for e in inputs.iter().chain(reach["legend"].as_array().unwrap()) {
            assert!(usable(e), "{size}: {e} is hidden or covered");
        }
        assert_eq!(reach["legend"].as_array().unwrap().len(), sliders, "{size}: a legend entry per curve");
        let shot = image::open(dir.join(format!("page_{w}x{h}.png"))).unwrap();
        assert_eq!((shot.width(), shot.height()), (w, h));
    }
}

#[test]
fn the_page_fits_windows_from_800x600_up_with_the_face_taking_the_room() {
    let dir = tempfile::tempdir().unwrap();
    let face = dir.path().join("face.glb");
    common::build_sample(&face, &[]);
    let Some(r) = layout_tour(dir.path(), &face, "jaw") else { return };
    check_layout(&r, dir.path(), "the sample", 10, 3);
}

/// The sample's layout with each region cut in two (`jaw_a`, `jaw_b`, ...), its hierarchy too.
fn twenty_regions() -> String {
    let text = std::fs::read_to_string(common::root().join("samples/layout.toml")).unwrap();
    let mut layout: toml::Table = text.parse().unwrap();
    let mut halves = Vec::new();
    for region in layout["region"].as_array().unwrap() {
        let (name, markers) = (region["name"].as_str().unwrap(), region["markers"].as_array().unwrap());
        let (a, b) = markers.split_at(markers.len() / 2);
        for (half, part) in [("a", a), ("b", b)] {
            let mut r = region.as_table().unwrap().clone();
            r.insert("name".into(), format!("{name}_{half}").into());
            r.insert("markers".into(), toml::Value::Array(part.to_vec()));
            r.insert("components".into(), 2.into());
            halves.push(toml::Value::Table(r));
        }
    }
    layout.insert("region".into(), toml::Value::Array(halves));
    for node in layout["node"].as_array_mut().unwrap() {
        let children = node["children"].as_array().unwrap().clone();
        let regions = children.iter().flat_map(|c| {
            let c = c.as_str().unwrap();
            if c.ends_with("_face") || c == "face" {
                vec![c.to_string()]
            } else {
                vec![format!("{c}_a"), format!("{c}_b")]
            }
        });
        node["children"] = toml::Value::Array(regions.map(Into::into).collect());
    }
    toml::to_string(&layout).unwrap()
}

#[test]
fn a_layout_of_twenty_regions_keeps_every_region_and_slider_in_reach() {
    let dir = tempfile::tempdir().unwrap();
    let layout = dir.path().join("twenty.toml");
    std::fs::write(&layout, twenty_regions()).unwrap();
    let face = dir.path().join("twenty.glb");
    let samples = common::root().join("samples");
    let mut build = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    build.args(["-q", "build", "--mocap"]).arg(samples.join("take.c3d")).arg("--mesh").arg(samples.join("face.obj"));
    build.arg("--layout").arg(&layout).arg("-o").arg(&face).assert().success();
    let Some(r) = layout_tour(dir.path(), &face, "jaw_b") else { return };
    check_layout(&r, dir.path(), "twenty regions", 20, 2);
}

/// A real performance of `../shared/data/performances/` played on the ICT rig as a marker capture
/// (`sample --from-weights`), built on the ICT head and solved onto the ICT rig: the two assets,
/// or `None` with a notice without the shared data.
fn ict_assets(dir: &Path) -> Option<(std::path::PathBuf, std::path::PathBuf)> {
    let weights = common::shared("data/performances/live-link-face/facial.csv")?;
    let rig = common::shared("data/rigs/ict-facekit-arkit.glb")?;
    let mesh = common::shared("data/meshes/ict-facekit/generic_neutral_mesh.obj")?;
    let layout = common::root().join("docs/ict-layout.toml");
    let run = |args: &[&std::ffi::OsStr]| {
        assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("-q").args(args).assert().success();
    };
    let o = |p: &Path| p.as_os_str().to_owned();
    run(&[
        "sample".as_ref(),
        "--from-weights".as_ref(),
        &o(&weights),
        "--rig".as_ref(),
        &o(&rig),
        "--layout".as_ref(),
        &o(&layout),
        "-o".as_ref(),
        dir.as_os_str(),
    ]);
    let take = dir.join("facial.c3d");
    let (head, solved) = (dir.join("head.glb"), dir.join("solved.glb"));
    run(&[
        "build".as_ref(),
        "--mocap".as_ref(),
        &o(&take),
        "--mesh".as_ref(),
        &o(&mesh),
        "--layout".as_ref(),
        &o(&layout),
        "-o".as_ref(),
        &o(&head),
    ]);
    run(&[
        "build".as_ref(),
        "--mocap".as_ref(),
        &o(&take),
        "--rig".as_ref(),
        &o(&rig),
        "--layout".as_ref(),
        &o(&layout),
        "-o".as_ref(),
        &o(&solved),
    ]);
    Some((head, solved))
}

#[test]
fn a_real_performance_on_the_ict_head_and_its_rig_keeps_every_control_in_reach() {
    let dir = tempfile::tempdir().unwrap();
    let Some((head, solved)) = ict_assets(dir.path()) else { return };
    let Some(r) = layout_tour(dir.path(), &head, "jaw") else { return };
    check_layout(&r, dir.path(), "the ICT head", 10, 3);
    // The rig's 53 shapes: the mouth's 23 in one group, its legend wrapped inside the window.
    let Some(r) = layout_tour(dir.path(), &solved, "mouth") else { return };
    check_layout(&r, dir.path(), "the ICT rig", 6, 23);
}
