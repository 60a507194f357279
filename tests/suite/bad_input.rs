//! Bad input, signals and corrupt logs: each case once made `mjslam` panic, exit 0 with NaN,
//! exhaust memory, hang, lose its log or print MuJoCo's own multi-line messages. Every one now
//! ends in success with finite output, or in one error line with exit status 1.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mjslam::log::mcap::McapSink;
use mjslam::mission::Mission;
use mjslam::run::{Event, NoSink, RunStart, Sink};
use mjslam::scenario::Gate;

fn mjslam(args: &[&str], cwd: &Path) -> Output {
    common::mjslam()
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs")
}

/// The one error line of a failed command (exit status 1, no panic, nothing else on stderr).
fn one_line_error(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "a panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "got: {stderr}");
    lines[0].to_owned()
}

/// A short two_rows mission in `dir` with absolute model paths; `extra` is appended (TOML
/// tables), `edit` rewrites the text first.
fn scenario(dir: &Path, extra: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let repo = common::repo();
    let text = format!(
        "world = \"{}\"\nrobot = \"{}\"\nduration = 2.0\nseed = 1\nstart = [0.0, 0.0, 0.0]\n\n\
         [route]\nwaypoints = [[1.0, 0.0]]\n\n{extra}\n",
        repo.join("models/worlds/two_rows.xml").display(),
        repo.join("models/diffbot.urdf").display(),
    );
    let path = dir.join("s.toml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn hostile_numbers_are_one_line_errors_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let same = |t: String| t;
    let slam = "[slam]\nfeatures = [\"points\"]\n";
    for (extra, edit, key) in [
        (
            format!("{slam}line_new_gate = {{ probability = 1.5 }}"),
            None,
            "slam.line_new_gate.probability",
        ),
        (
            format!("{slam}line_new_gate = {{ probability = -0.5 }}"),
            None,
            "slam.line_new_gate.probability",
        ),
        (
            format!("{slam}line_new_gate = {{ probability = nan }}"),
            None,
            "slam.line_new_gate.probability",
        ),
        (
            format!("{slam}line_gate = {{ d2 = -1.0 }}"),
            None,
            "slam.line_gate.d2",
        ),
        (
            format!("{slam}line_gate = {{ d2 = nan }}"),
            None,
            "slam.line_gate.d2",
        ),
        (
            "[encoders]\nslip_std = 1e150".into(),
            None,
            "encoders.slip_std",
        ),
        (
            "[encoders]\ntick_noise_std = 1e308".into(),
            None,
            "encoders.tick_noise_std",
        ),
        ("[marks]\nrange_std = 1e160".into(), None, "marks.range_std"),
        (
            "[marks]\nmin_incidence = 1.5".into(),
            None,
            "marks.min_incidence",
        ),
        (format!("{slam}iterations = 0"), None, "slam.iterations"),
        (
            format!("{slam}iterations = 3\nlinearization = \"fej\""),
            None,
            "slam.iterations",
        ),
        (
            format!("{slam}iterations = 3\nupdate = \"sequential\""),
            None,
            "slam.iterations",
        ),
        (
            "[lidar]\noutages = [[5.0, 1.0]]".into(),
            None,
            "lidar.outages[0]",
        ),
        (
            "[lidar]\noutages = [[0.0, 1.0], [-1.0, inf]]".into(),
            None,
            "lidar.outages[1]",
        ),
        (
            "[marks]\nbearing_std = 1e160".into(),
            None,
            "marks.bearing_std",
        ),
        (
            "[physics]\ntimestep = 1e-10".into(),
            None,
            "physics.timestep",
        ),
        (
            String::new(),
            Some(("start = [0.0, 0.0, 0.0]", "start = [1e308, 0.0, 0.0]")),
            "start",
        ),
        (
            String::new(),
            Some(("duration = 2.0", "duration = inf")),
            "duration",
        ),
        ("[grid]\nresolution = 0.001".into(), None, "grid.resolution"),
        ("[grid]\ntolerance = inf".into(), None, "grid.tolerance"),
        (
            "[grid]\nhit_probability = 0.4".into(),
            None,
            "grid.hit_probability",
        ),
        (
            "[grid]\nmiss_probability = nan".into(),
            None,
            "grid.miss_probability",
        ),
        (
            "[grid]\nclear_range = -1.0".into(),
            None,
            "grid.clear_range",
        ),
        (
            "[expect]\ngrid_f1_min = 2.0".into(),
            None,
            "expect.grid_f1_min",
        ),
        (
            format!("{slam}\n[estimator]\nkind = \"graph\"\nkeyframe_distance = 0.0"),
            None,
            "estimator.keyframe_distance",
        ),
        (
            format!("{slam}\n[estimator]\nkind = \"graph\"\nkeyframe_angle_deg = 400.0"),
            None,
            "estimator.keyframe_angle_deg",
        ),
        (
            format!("{slam}\n[estimator]\nkind = \"graph\"\nlocal_keyframes = 0"),
            None,
            "estimator.local_keyframes",
        ),
        (
            format!("{slam}\n[estimator]\nkind = \"graph\"\nclosure_distance = inf"),
            None,
            "estimator.closure_distance",
        ),
        (
            format!("{slam}\n[estimator]\nkind = \"ekf\"\nlocal_keyframes = 5"),
            None,
            "estimator.local_keyframes",
        ),
        // Valid, but the forest's true grid at 5 mm would hold 650 million cells.
        (
            format!("{slam}\n[grid]\nresolution = 0.005"),
            Some(("two_rows.xml", "forest.xml")),
            "grid.resolution",
        ),
    ] {
        let path = scenario(dir.path(), &extra, |t| match edit {
            Some((from, to)) => t.replace(from, to),
            None => same(t),
        });
        let err = one_line_error(&mjslam(&["run", path.to_str().unwrap()], dir.path()));
        assert!(
            err.contains(&path.display().to_string())
                && err.contains(key)
                && err.contains("expected"),
            "{key}: {err}"
        );
    }
}

#[test]
fn four_billion_laps_run_without_unrolling_the_route() {
    let dir = tempfile::tempdir().unwrap();
    let path = scenario(dir.path(), "", |t| {
        t.replace("[route]\n", "[route]\nlaps = 4294967295\n")
    });
    let (stdout, _) = finite_success(&mjslam(&["run", path.to_str().unwrap()], dir.path()));
    assert!(stdout.contains("route not finished"), "{stdout}");
}

/// The output of a command that succeeded with a summary free of `inf` and `NaN`: stdout and
/// stderr.
fn finite_success(out: &Output) -> (String, String) {
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert!(out.status.success(), "{stderr}");
    assert!(
        !stdout.contains("NaN") && !stdout.contains("inf"),
        "{stdout}"
    );
    (stdout, stderr)
}

#[test]
fn echoed_input_is_capped_and_control_characters_escaped() {
    let dir = tempfile::tempdir().unwrap();
    let long_key = "k".repeat(20_000_000);
    let path = scenario(dir.path(), &format!("[lidar]\n{long_key} = 1"), |t| t);
    let err = one_line_error(&mjslam(&["run", path.to_str().unwrap()], dir.path()));
    assert!(err.len() < 1000, "{} characters echoed", err.len());
    let path = scenario(dir.path(), "[lidar]\n\"bad\u{1b}[31mkey\" = 1", |t| t);
    let out = mjslam(&["run", path.to_str().unwrap()], dir.path());
    let err = one_line_error(&out);
    assert!(!err.contains('\u{1b}'), "a raw escape character: {err:?}");
    assert!(err.contains("\\u{1b}"), "{err}");
}

#[test]
fn an_unwritable_out_folder_fails_before_the_mission() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "").unwrap();
    let path = scenario(dir.path(), "", |t| {
        t.replace("duration = 2.0", "duration = 600.0")
    });
    let out_dir = file.join("out");
    let t0 = std::time::Instant::now();
    let out = mjslam(
        &[
            "run",
            path.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ],
        dir.path(),
    );
    let err = one_line_error(&out);
    assert!(err.contains("--out") && err.contains("a_file/out"), "{err}");
    assert!(
        String::from_utf8_lossy(&out.stdout).is_empty(),
        "the mission ran"
    );
    // 600 simulated seconds take several wall seconds; failing first takes none of them.
    assert!(t0.elapsed().as_secs_f64() < 3.0, "{:?}", t0.elapsed());
}

#[test]
fn a_full_disk_under_a_log_is_a_one_line_error_naming_the_file() {
    // /dev/full accepts the file's creation and refuses every write (ENOSPC): the writers
    // meet the error on their own threads (the MCAP's buffered chunks, rerun's file sink),
    // and it must still come back as the run's one error, naming the file.
    if !Path::new("/dev/full").exists() {
        eprintln!("no /dev/full here: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = scenario(dir.path(), "", |t| t);
    let out_dir = dir.path().join("out");
    for log in [
        &["--mcap", "/dev/full"][..],
        &["--mcap", "/dev/full", "--mcap-profile", "ros2"],
        &["--rrd", "/dev/full"],
    ] {
        let mut args = vec![
            "run",
            path.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(log);
        let err = one_line_error(&mjslam(&args, dir.path()));
        assert!(
            err.contains("/dev/full") && err.contains("No space left on device"),
            "{log:?}: {err}"
        );
    }
}

/// A world file in `dir` made from two_rows.xml by `edit`.
fn world(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(common::repo().join("models/worlds/two_rows.xml")).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// Runs a short mission on `world`; returns the command's output.
fn run_world(dir: &Path, world: &Path, robot: Option<&Path>) -> Output {
    let repo = common::repo();
    let robot = robot.map_or_else(|| repo.join("models/diffbot.urdf"), Path::to_owned);
    let text = format!(
        "world = \"{}\"\nrobot = \"{}\"\nduration = 3.0\n\n[route]\nwaypoints = [[2.0, 0.0]]\n",
        world.display(),
        robot.display()
    );
    let path = dir.join("w.toml");
    std::fs::write(&path, text).unwrap();
    mjslam(&["run", path.to_str().unwrap()], dir)
}

#[test]
fn worlds_may_include_sibling_files_and_meshes() {
    let dir = tempfile::tempdir().unwrap();
    // Half the marks in a sibling file, and a mesh box beside them.
    std::fs::write(
        dir.path().join("extra.xml"),
        "<mujoco><worldbody>\
           <geom name=\"mark_9\" type=\"cylinder\" pos=\"0 3 0.6\" size=\"0.08 0.6\"/>\
           <geom name=\"crate\" type=\"mesh\" mesh=\"crate\" pos=\"4 3 0.25\"/>\
         </worldbody></mujoco>",
    )
    .unwrap();
    let mut obj = String::new();
    for x in [-0.25, 0.25] {
        for y in [-0.25, 0.25] {
            for z in [-0.25, 0.25] {
                obj.push_str(&format!("v {x} {y} {z}\n"));
            }
        }
    }
    obj.push_str("f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n");
    std::fs::write(dir.path().join("crate.obj"), obj).unwrap();
    let path = world(dir.path(), "w.xml", |t| {
        t.replace(
            "<asset>",
            "<asset>\n    <mesh name=\"crate\" file=\"crate.obj\"/>",
        )
        .replace(
            "</worldbody>",
            "</worldbody>\n  <include file=\"extra.xml\"/>",
        )
    });
    let out = run_world(dir.path(), &path, None);
    common::assert_ok(&out);
    assert!(
        !dir.path().join("MUJOCO_LOG.TXT").exists(),
        "MuJoCo wrote its log into the current folder"
    );
}

#[test]
fn models_mujoco_refuses_are_one_line_errors_and_leave_no_log_file() {
    let dir = tempfile::tempdir().unwrap();
    // MuJoCo ends the process itself on this one (too little memory for the data).
    let tiny = world(dir.path(), "tiny.xml", |t| {
        t.replace("<visual>", "<size memory=\"2K\"/>\n  <visual>")
    });
    let err = one_line_error(&run_world(dir.path(), &tiny, None));
    assert!(err.contains("MuJoCo"), "{err}");
    assert!(
        !dir.path().join("MUJOCO_LOG.TXT").exists(),
        "MuJoCo wrote its log into the current folder"
    );
}

/// The shipped URDF with `edit` applied, in `dir`.
fn urdf(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(common::repo().join("models/diffbot.urdf")).unwrap();
    let path = dir.join("robot.urdf");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn broken_robots_are_reported_against_their_urdf() {
    let dir = tempfile::tempdir().unwrap();
    let two_rows = common::repo().join("models/worlds/two_rows.xml");
    let text = std::fs::read_to_string(common::repo().join("models/diffbot.urdf")).unwrap();
    // The wheel radius is the first cylinder radius in the file.
    let wheel = text
        .split("<cylinder")
        .nth(1)
        .and_then(|c| c.split("radius=\"").nth(1))
        .and_then(|r| r.split('"').next())
        .expect("a wheel cylinder")
        .to_owned();
    let com = text
        .split("<inertial>")
        .nth(1)
        .and_then(|i| i.split("<origin xyz=\"").nth(1))
        .and_then(|o| o.split('"').next())
        .expect("an inertial origin")
        .to_owned();
    let deep = format!("{}{}", "<a>".repeat(20_000), "</a>".repeat(20_000));
    for (edit, expected) in [
        (
            text.replacen(&format!("radius=\"{wheel}\""), "radius=\"0\"", 1),
            "wheel radius",
        ),
        (
            text.replacen(&format!("radius=\"{wheel}\""), "radius=\"1e300\"", 1),
            "wheel radius",
        ),
        (
            text.replacen(
                &format!("<origin xyz=\"{com}\""),
                "<origin xyz=\"nan 0 0\"",
                1,
            ),
            "centre of mass",
        ),
        (
            text.replacen("</robot>", &format!("{deep}</robot>"), 1),
            "nested",
        ),
    ] {
        let robot = urdf(dir.path(), |_| edit.clone());
        let err = one_line_error(&run_world(dir.path(), &two_rows, Some(&robot)));
        assert!(
            err.contains(&robot.display().to_string()) && err.contains(expected),
            "{expected}: {err}"
        );
    }
}

#[test]
fn a_robot_that_falls_or_flies_ends_the_run_with_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let no_floor = world(dir.path(), "no_floor.xml", |t| {
        t.lines()
            .filter(|l| !l.contains("name=\"floor\" type=\"plane\""))
            .collect::<Vec<_>>()
            .join("\n")
    });
    let up = world(dir.path(), "up.xml", |t| {
        t.replace("<visual>", "<option gravity=\"0 0 9.81\"/>\n  <visual>")
    });
    for w in [no_floor, up] {
        let err = one_line_error(&run_world(dir.path(), &w, None));
        assert!(
            err.contains(&w.display().to_string())
                && err.contains("left the floor")
                && err.contains("at t ="),
            "{err}"
        );
    }
}

/// A 20 s two_rows log written in-process.
fn two_rows_log(path: &Path) {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 20.0;
    let mut sink = McapSink::create(path).unwrap();
    let summary = Mission::new(s).unwrap().run(&mut sink).unwrap();
    sink.finish(Some(&summary.end)).unwrap();
}

fn replay(path: &Path) -> anyhow::Result<mjslam::replay::mcap::Replay> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    mjslam::replay::mcap::replay(path, Default::default(), &mut NoSink, &stop)
}

/// The chunks of an MCAP file: (offset, length) of each chunk record.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset as usize, c.chunk_length as usize))
        .collect()
}

#[test]
fn corrupt_logs_never_replay_garbage() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    two_rows_log(&path);
    let full = replay(&path).unwrap();
    assert!(full.warning.is_none() && full.notes.is_empty());
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 10, "{} chunks", chunks.len());
    let check = |name: &str, data: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        match replay(&p) {
            // What is replayed is the start of the run, exactly, unless the replay says it
            // skipped over missing messages.
            Ok(r) => {
                if r.notes.iter().all(|n| !n.contains("missing")) {
                    assert!(r.steps.len() <= full.steps.len(), "{name}");
                    assert!(
                        r.steps[..] == full.steps[..r.steps.len()],
                        "{name}: a different estimate"
                    );
                }
                assert!(r.steps.iter().all(|s| s.pose.x.is_finite()), "{name}");
                Some(r)
            }
            Err(e) => {
                let msg = format!("{e:#}");
                assert!(msg.contains(name) && !msg.contains('\n'), "{name}: {msg}");
                None
            }
        }
    };
    // One flipped byte in the middle of the fourth chunk: it no longer decompresses (or, if it
    // still did, its CRC would fail), the replay stops there.
    let (off, len) = chunks[3];
    let mut flipped = bytes.clone();
    flipped[off + len / 2] ^= 0x20;
    let r = check("flip.mcap", &flipped).expect("the first chunks replay");
    let w = r.warning.expect("a warning");
    assert!(
        w.contains("ends early")
            && (w.contains("does not decompress") || w.to_lowercase().contains("crc")),
        "{w}"
    );
    assert!(r.steps.len() < full.steps.len());
    // A hostile record length (the chunk's) and a hostile decompressed size: no huge allocation.
    for field in [1, 9 + 16] {
        let mut hostile = bytes.clone();
        hostile[off + field..off + field + 8].copy_from_slice(&(u64::MAX / 3).to_le_bytes());
        check(&format!("hostile{field}.mcap"), &hostile);
    }
    // A dropped chunk: the replay goes on past it and says what is missing.
    let mut dropped = bytes[..off].to_vec();
    dropped.extend_from_slice(&bytes[off + len..]);
    let p = dir.path().join("dropped.mcap");
    std::fs::write(&p, &dropped).unwrap();
    let r = replay(&p).unwrap();
    assert!(
        r.notes.iter().any(|n| n.contains("missing")),
        "{:?}",
        r.notes
    );
    // A duplicated chunk: every message is replayed once, so the estimate is the full one.
    let mut twice = bytes[..off + len].to_vec();
    twice.extend_from_slice(&bytes[off..]);
    let r = check("twice.mcap", &twice).unwrap();
    assert!(r.notes.iter().any(|n| n.contains("twice")), "{:?}", r.notes);
    assert_eq!(r.steps.len(), full.steps.len());
    // Random flips anywhere (seeded): never a panic, never a different estimate.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for k in 0..40 {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let at = (state >> 16) as usize % bytes.len();
        let mut b = bytes.clone();
        b[at] ^= 1 << (state % 8);
        check(&format!("random{k}.mcap"), &b);
    }
}

#[test]
fn a_recorded_scenario_out_of_range_is_an_error_on_replay() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("forged.mcap");
    let loaded = common::scenario("two_rows.toml");
    let mut s = loaded.scenario.clone();
    s.slam.as_mut().unwrap().line_new_gate = Some(Gate::Probability(1.5));
    let mut sink = McapSink::create(&path).unwrap();
    sink.event(&Event::Start(Box::new(RunStart {
        scenario_toml: s.to_toml(&loaded.path).unwrap(),
        scenario_path: "forged.toml".into(),
        start: Default::default(),
        sensor: Default::default(),
        truth: Default::default(),
        encoders: Vec::new(),
        description: None,
        true_grid: None,
    })));
    sink.finish(None).unwrap();
    let err = one_line_error(&mjslam(&["replay", path.to_str().unwrap()], dir.path()));
    assert!(
        err.contains("forged.mcap") && err.contains("slam.line_new_gate.probability"),
        "{err}"
    );
}

#[test]
fn replaying_with_features_the_log_lacks_warns() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("points.mcap");
    two_rows_log(&path);
    let office = common::repo().join("scenarios/office.toml");
    let out = mjslam(
        &[
            "replay",
            path.to_str().unwrap(),
            "--scenario",
            office.to_str().unwrap(),
        ],
        dir.path(),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning:") && stderr.contains("/perception/lines"),
        "{stderr}"
    );
}

#[test]
fn sigterm_at_any_moment_leaves_complete_logs() {
    let mut finished = 0;
    for delay_ms in [0u64, 15, 40, 150, 1500] {
        let dir = tempfile::tempdir().unwrap();
        let (mcap, rrd, child) = common::long_logged_run(dir.path());
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let kill = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{delay_ms} ms: {stderr}");
        if !mcap.exists() {
            // The signal came before the logs existed: nothing to finish.
            assert!(!rrd.exists(), "{delay_ms} ms");
            continue;
        }
        assert_eq!(out.status.code(), Some(1), "{delay_ms} ms: {stderr}");
        assert!(
            stderr.contains("interrupted at t ="),
            "{delay_ms} ms: {stderr}"
        );
        let read = Command::new(common::venv("python"))
            .arg(common::repo().join("tests/py/read_mcap.py"))
            .arg(&mcap)
            .output()
            .unwrap();
        assert!(
            read.status.success(),
            "{delay_ms} ms: {}",
            String::from_utf8_lossy(&read.stderr)
        );
        let r: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
        assert!(
            r["statistics_messages"].as_u64().is_some(),
            "{delay_ms} ms: no summary"
        );
        assert_eq!(r["counts"]["/run/end"].as_u64(), Some(1), "{delay_ms} ms");
        common::assert_rrd_verifies(&rrd, &format!("{delay_ms} ms"));
        finished += 1;
    }
    // The later signals all came with the logs open.
    assert!(
        finished >= 2,
        "only {finished} runs had logs when the signal came"
    );
}

#[test]
fn sighup_is_handled_as_ctrl_c() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, _rrd, child) = common::long_logged_run(dir.path());
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0) < 100_000 {
        assert!(t0.elapsed().as_secs() < 60, "the log never grew");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("interrupted at t ="), "{stderr}");
}

#[test]
fn a_killed_run_loses_at_most_a_simulated_second() {
    // Every chunk spans at most one simulated second of messages, so SIGKILL, which leaves the
    // open chunk unwritten, loses at most that.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    two_rows_log(&path);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    for c in &summary.chunk_indexes {
        let span = c.message_end_time - c.message_start_time;
        assert!(span <= 1_000_000_000, "a chunk spans {span} ns");
    }
}

// ------------------------------------------------------------------------------------------
// Hostile input, part two: numbers that pass a loose range and break the arithmetic behind
// it, huge finite values in logs, what a file claims against what it holds, inputs the
// physics cannot mean, faults named where they are, and metrics without data.

/// Runs `mjslam` under an address-space limit (`RLIMIT_AS`, KiB) and returns its output and
/// its peak resident memory (bytes). The peak is the kernel's (`ru_maxrss`) as a small Python
/// parent reads it for its child: a child the test process spawned itself would report the
/// test process's own peak, which a `vfork`-style spawn shares until the `exec`.
fn mjslam_limited(args: &[&str], cwd: &Path, limit_kib: u64) -> (Output, u64) {
    let peak = tempfile::NamedTempFile::new().unwrap();
    let script = "import resource, subprocess, sys\n\
        limit = int(sys.argv[2]) * 1024\n\
        def cap():\n    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))\n\
        r = subprocess.run(sys.argv[3:], preexec_fn=cap)\n\
        open(sys.argv[1], 'w').write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))\n\
        sys.exit(r.returncode if r.returncode >= 0 else 128 - r.returncode)\n";
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(peak.path())
        .arg(limit_kib.to_string())
        .arg(env!("CARGO_BIN_EXE_mjslam"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("python3 runs");
    let kib: u64 = std::fs::read_to_string(peak.path())
        .unwrap()
        .trim()
        .parse()
        .expect("the peak");
    (out, kib * 1024)
}

/// The robot's numbers must be ones the simulation and the odometry can carry: values that
/// passed the old "(0, 10] m" check and then overflowed the tick counter (a 1e-300 m wheel),
/// made the robot stand on its chassis or its lidar, or let it fall over are refused against
/// the URDF, naming the element.
#[test]
fn robot_numbers_the_arithmetic_cannot_carry_are_refused_against_the_urdf() {
    let dir = tempfile::tempdir().unwrap();
    let two_rows = common::repo().join("models/worlds/two_rows.xml");
    let text = std::fs::read_to_string(common::repo().join("models/diffbot.urdf")).unwrap();
    let wheel = |r: &str| {
        text.replace(
            "<cylinder radius=\"0.05\" length=\"0.03\"/>",
            &format!("<cylinder radius=\"{r}\" length=\"0.03\"/>"),
        )
    };
    let track = |y: &str| {
        text.replace(
            "<origin xyz=\"0 0.15 0\"/>",
            &format!("<origin xyz=\"0 {y} 0\"/>"),
        )
        .replace(
            "<origin xyz=\"0 -0.15 0\"/>",
            &format!("<origin xyz=\"0 -{y} 0\"/>"),
        )
    };
    let cases = [
        (wheel("1e-300"), "wheel radius"),
        (wheel("1e-9"), "wheel radius"),
        (wheel("0.004"), "wheel radius"),
        (wheel("1.5"), "wheel radius"),
        (wheel("10"), "wheel radius"),
        (track("1e-12"), "apart"),
        (track("0.01"), "apart"),
        (track("3"), "apart"),
        (
            text.replace(
                "ticks_per_revolution=\"",
                "ticks_per_revolution=\"9999999999",
            ),
            "ticks_per_revolution",
        ),
        (
            text.replace(
                "<origin xyz=\"0.05 0 0.11\"/>",
                "<origin xyz=\"0.05 0 -5\"/>",
            ),
            "lidar",
        ),
        (
            text.replace(
                "<origin xyz=\"0.11 0 -0.03\"/>",
                "<origin xyz=\"0.11 0 -0.5\"/>",
            ),
            "caster",
        ),
        (
            text.replace(
                "<origin xyz=\"-0.13 0 -0.03\"/>",
                "<origin xyz=\"-0.13 0 0.4\"/>",
            ),
            "caster",
        ),
    ];
    for (edit, expected) in cases {
        assert_ne!(edit, text, "{expected}: the edit did not apply");
        let robot = urdf(dir.path(), |_| edit.clone());
        let err = one_line_error(&run_world(dir.path(), &two_rows, Some(&robot)));
        assert!(
            err.contains(&robot.display().to_string())
                && err.contains(expected)
                && err.contains("expected")
                && err.len() < 400,
            "{expected}: {err}"
        );
    }
    // A name that would end the generated model's attribute goes in escaped: the run works.
    let robot = urdf(dir.path(), |t| {
        t.replace(
            "<robot name=\"diffbot\">",
            "<robot name=\"d&quot;i&lt;ff'&amp;\">",
        )
    });
    let out = run_world(dir.path(), &two_rows, Some(&robot));
    common::assert_ok(&out);
}

/// The tick counts are a counter's: an increment across the counter's wrap is the few ticks
/// the wheel turned, not an overflow (a panic before).
#[test]
fn odometry_takes_an_increment_across_the_tick_counter_wrap() {
    use mjslam::hw::odometry::Odometry;
    use mjslam::msg::WheelTicks;
    let robot = common::robot();
    let per_tick =
        |w: &mjslam::robot::Wheel| std::f64::consts::TAU * w.radius / w.ticks_per_revolution as f64;
    for (from, turned) in [(i64::MAX - 4, 10i64), (i64::MIN + 3, -7), (i64::MAX, 1)] {
        let mut odo = Odometry::new(&robot, &Default::default(), Default::default());
        let t = |stamp_ns, left: i64, right: i64| WheelTicks {
            stamp_ns,
            left,
            right,
        };
        assert!(odo.update(&t(0, from, from)).is_none());
        let d = odo
            .update(&t(
                10_000_000,
                from.wrapping_add(turned),
                from.wrapping_add(turned),
            ))
            .expect("an increment");
        let expected =
            turned as f64 * 0.5 * (per_tick(&robot.left_wheel) + per_tick(&robot.right_wheel));
        assert!(
            (d.dx - expected).abs() < 1e-12 && d.dtheta.abs() < 1e-12,
            "{from} + {turned}: {d:?}"
        );
    }
}

/// A two_rows log forged message by message: the recorded scenario, the start, then what
/// `write` sends.
fn forged_log(path: &Path, write: impl FnOnce(&mut McapSink)) {
    let loaded = common::scenario("two_rows.toml");
    let mut sink = McapSink::create(path).unwrap();
    sink.event(&Event::Start(Box::new(RunStart {
        scenario_toml: loaded.scenario.to_toml(&loaded.path).unwrap(),
        scenario_path: "forged.toml".into(),
        start: Default::default(),
        sensor: Default::default(),
        truth: Default::default(),
        encoders: Vec::new(),
        description: None,
        true_grid: None,
    })));
    write(&mut sink);
    sink.finish(None).unwrap();
}

fn increment(edit: impl FnOnce(&mut mjslam::msg::OdometryDelta)) -> mjslam::msg::OdometryDelta {
    let mut d = mjslam::msg::OdometryDelta {
        start_ns: 0,
        stamp_ns: 10_000_000,
        dx: 0.01,
        dy: 0.0,
        dtheta: 0.001,
        covariance: [[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]],
    };
    edit(&mut d);
    d
}

fn marks(edit: impl FnOnce(&mut mjslam::msg::PointObs)) -> mjslam::msg::PointScan {
    let mut m = mjslam::msg::PointObs {
        range: 3.0,
        bearing: 0.2,
        covariance: [[1e-4, 0.0], [0.0, 1e-4]],
        id: None,
        shared: None,
        radius_gain: None,
    };
    edit(&mut m);
    mjslam::msg::PointScan {
        stamp_ns: 10_000_000,
        sensor: Default::default(),
        marks: vec![m],
    }
}

/// Huge finite numbers, and covariances that are none, in a log are refused at the reader in
/// one line that names the file, the message and the field; before, `dx = 1e308` ended with
/// exit 0 and "SLAM final error inf m", and zero mark covariances 107 m off.
#[test]
fn huge_finite_values_and_false_covariances_in_a_log_are_refused_naming_the_message() {
    use mjslam::msg::{OdometryDelta, PointScan};
    let dir = tempfile::tempdir().unwrap();
    let odometry = |d: OdometryDelta| {
        move |s: &mut McapSink| {
            s.event(&Event::Odometry(mjslam::run::OdometryReading {
                stamp_ns: d.stamp_ns,
                delta: Some(d),
                pose: Default::default(),
            }))
        }
    };
    let scan = |m: PointScan| {
        move |s: &mut McapSink| {
            let truth = mjslam::ObservationTruth {
                stamp_ns: m.stamp_ns,
                marks: vec![None; m.marks.len()],
                lines: Vec::new(),
            };
            s.event(&Event::Marks(Box::new(m)));
            s.event(&Event::ObservationTruth(Box::new(truth)));
        }
    };
    type Forge = Box<dyn FnOnce(&mut McapSink)>;
    let cases: Vec<(Forge, &str, &str)> = vec![
        (
            Box::new(odometry(increment(|d| d.dx = 1e308))),
            "/odometry",
            "dx",
        ),
        (
            Box::new(odometry(increment(|d| d.dy = -3e4))),
            "/odometry",
            "dy",
        ),
        (
            Box::new(odometry(increment(|d| d.dtheta = 1e12))),
            "/odometry",
            "dtheta",
        ),
        (
            Box::new(odometry(increment(|d| d.covariance[0][0] = -1e-6))),
            "/odometry",
            "covariance",
        ),
        (
            Box::new(odometry(increment(|d| d.covariance[0][1] = 5e-7))),
            "/odometry",
            "covariance",
        ),
        (
            Box::new(odometry(increment(|d| d.covariance[2][2] = 1e300))),
            "/odometry",
            "covariance",
        ),
        (
            Box::new(scan(marks(|m| m.range = 1e308))),
            "marks",
            "marks[0].range",
        ),
        (
            Box::new(scan(marks(|m| m.range = 5e3))),
            "marks",
            "marks[0].range",
        ),
        (
            Box::new(scan(marks(|m| m.bearing = -1e20))),
            "marks",
            "marks[0].bearing",
        ),
        (
            Box::new(scan(marks(|m| m.covariance = [[0.0; 2]; 2]))),
            "marks",
            "marks[0].covariance",
        ),
        (
            Box::new(scan(marks(|m| m.covariance = [[1e-4, 2e-4], [2e-4, 1e-4]]))),
            "marks",
            "marks[0].covariance",
        ),
        (
            Box::new(scan(marks(|m| m.covariance[1][1] = -1e-4))),
            "marks",
            "marks[0].covariance",
        ),
        (
            Box::new(|s: &mut McapSink| {
                s.event(&Event::TruePose {
                    stamp_ns: 5,
                    pose: mjslam::Pose2::new(1e308, 0.0, 0.0),
                })
            }),
            "/truth/pose",
            "pose.x",
        ),
        (
            Box::new(|s: &mut McapSink| {
                let scan =
                    mjslam::msg::LaserScan::instant(5, -1.0, 0.5, 0.1, 10.0, vec![1.0, 1e308, 2.0]);
                s.event(&Event::Scan(Box::new(mjslam::run::Scan {
                    scan,
                    truth: Vec::new(),
                })))
            }),
            "/lidar/scan",
            "ranges[1]",
        ),
        (
            Box::new(|s: &mut McapSink| {
                s.event(&Event::Walkers {
                    stamp_ns: 5,
                    walkers: vec![mjslam::truth::WalkerTruth {
                        name: "w".into(),
                        position: [0.0, -7e300],
                        radius: 0.3,
                        height: 1.7,
                    }],
                })
            }),
            "walkers",
            "walkers[0]",
        ),
    ];
    for (k, (write, topic, field)) in cases.into_iter().enumerate() {
        let path = dir.path().join(format!("forged{k}.mcap"));
        forged_log(&path, write);
        let out = mjslam(&["replay", path.to_str().unwrap()], dir.path());
        let err = one_line_error(&out);
        assert!(
            err.contains(&path.display().to_string())
                && err.contains(topic)
                && err.contains(field)
                && err.contains("expected")
                && !err.contains("inf m"),
            "{field}: {err}"
        );
    }
}

/// A scan that claims more observations than a lidar sees is refused at the reader, in memory
/// bounded by the file: 20 000 marks once made the filter allocate ~8.6 GB.
#[test]
fn a_scan_of_thousands_of_marks_is_refused_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    for n in [1001usize, 20_000] {
        let path = dir.path().join(format!("marks{n}.mcap"));
        forged_log(&path, |s| {
            let mut scan = marks(|_| {});
            scan.marks = (0..n)
                .map(|i| mjslam::msg::PointObs {
                    range: 1.0 + (i % 900) as f64,
                    bearing: (i as f64 * 0.37).sin(),
                    ..scan.marks[0].clone()
                })
                .collect();
            let truth = mjslam::ObservationTruth {
                stamp_ns: scan.stamp_ns,
                marks: vec![None; n],
                lines: Vec::new(),
            };
            s.event(&Event::Marks(Box::new(scan)));
            s.event(&Event::ObservationTruth(Box::new(truth)));
        });
        let (out, rss) = mjslam_limited(&["replay", path.to_str().unwrap()], dir.path(), 2 << 20);
        let err = one_line_error(&out);
        assert!(
            err.contains("/perception/marks") && err.contains(&format!("found {n}")),
            "{err}"
        );
        let bound = (64 << 20) + 8 * std::fs::metadata(&path).unwrap().len();
        assert!(rss < bound, "{n} marks: peak RSS {} MB", rss >> 20);
        eprintln!("{n} marks: refused, peak RSS {:.1} MB", rss as f64 / 1e6);
    }
}

/// The map stops growing where P would outgrow its bound (`MAX_STATE`: 512 MiB): the
/// observations beyond are dropped and counted, and the filter goes on.
#[test]
fn a_map_that_would_outgrow_the_state_bound_stops_there_and_counts_what_it_dropped() {
    use mjslam::msg::limits::MAX_STATE;
    let mut cfg = common::scenario("two_rows.toml").scenario.slam.unwrap();
    cfg.min_observations = 1;
    let mut slam = mjslam::slam::Slam::new(Default::default(), mjslam::harness::params(&cfg));
    let per_scan = 1000;
    let scans = 5;
    for s in 0..scans {
        let scan = mjslam::msg::PointScan {
            stamp_ns: s as u64,
            sensor: Default::default(),
            marks: (0..per_scan)
                .map(|i| {
                    // Marks 2 m apart on rings: each far outside the others' gates.
                    let k = s * per_scan + i;
                    mjslam::msg::PointObs {
                        range: 5.0 + 2.0 * (k / 100) as f64,
                        bearing: -3.1 + 0.062 * (k % 100) as f64,
                        covariance: [[1e-4, 0.0], [0.0, 1e-6]],
                        id: None,
                        shared: None,
                        radius_gain: None,
                    }
                })
                .collect(),
        };
        slam.observe_points(&scan);
    }
    let features = slam.ekf().features().len();
    assert_eq!(features, (MAX_STATE - 3) / 2, "the map stops at the bound");
    assert_eq!(slam.ekf().state().len(), 3 + 2 * features);
    assert_eq!(
        slam.refused_for_size(),
        (per_scan * scans - features) as u64,
        "every observation beyond the bound is counted"
    );
}

/// A world whose numbers no physics can mean is refused naming the world file and the element;
/// MuJoCo compiled a wall at `nan` and a `nan` friction without a word.
#[test]
fn worlds_with_numbers_no_physics_can_mean_are_refused_naming_the_geom() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::repo().join("models/worlds/two_rows.xml")).unwrap();
    let floor = text
        .lines()
        .find(|l| l.contains("<geom name=\"floor\""))
        .expect("a floor")
        .to_owned();
    for (k, (edit, element)) in [
        (floor.replace("friction=\"1 ", "friction=\"nan "), "geom `floor`"),
        (floor.replace("friction=\"1 ", "friction=\"-1 "), "geom `floor`"),
        (
            format!("{floor}\n    <geom name=\"wall_x\" type=\"box\" pos=\"nan 0 0.5\" size=\"1 0.1 0.5\"/>"),
            "geom `wall_x`",
        ),
        (
            format!("{floor}\n    <geom name=\"wall_y\" type=\"box\" pos=\"0 1e300 0.5\" size=\"1 0.1 0.5\"/>"),
            "geom `wall_y`",
        ),
        (
            format!("{floor}\n    <body name=\"cart\" pos=\"3 inf 0\"><geom type=\"sphere\" size=\"0.1\"/></body>"),
            "body `cart`",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let w = world(dir.path(), &format!("w{k}.xml"), |t| t.replace(&floor, &edit));
        let out = run_world(dir.path(), &w, None);
        assert!(edit != floor && out.status.code() == Some(1), "{element}: {edit}");
        let err = one_line_error(&out);
        assert!(
            err.contains(&w.display().to_string()) && err.contains(element) && err.contains("expected"),
            "{element}: {err}"
        );
    }
}

/// Errors stay one line whatever they echo: a garbage scenario recorded in a log (five lines
/// of the TOML parser before), a NUL byte, a 300-digit number, and MuJoCo's whole message
/// (mujoco-rs cut it at 100 bytes, mid-word).
#[test]
fn errors_stay_one_line_whole_and_short_whatever_they_echo() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.mcap");
    let mut sink = McapSink::create(&path).unwrap();
    sink.event(&Event::Start(Box::new(RunStart {
        scenario_toml: "duration = [[[\nnot toml at all\n\u{0}".into(),
        scenario_path: "garbage.toml".into(),
        start: Default::default(),
        sensor: Default::default(),
        truth: Default::default(),
        encoders: Vec::new(),
        description: None,
        true_grid: None,
    })));
    sink.finish(None).unwrap();
    let err = one_line_error(&mjslam(&["replay", path.to_str().unwrap()], dir.path()));
    assert!(
        err.contains("garbage.mcap") && err.contains("/run/start"),
        "{err}"
    );

    let s = scenario(dir.path(), "", |t| {
        t.replace("duration = 2.0", "duration = 2.0\n\u{0}x = 1")
    });
    let err = one_line_error(&mjslam(&["run", s.to_str().unwrap()], dir.path()));
    assert!(!err.contains('\u{0}') && err.contains("\\u{0}"), "{err:?}");

    for (extra, to, shown) in [
        ("", "duration = 1e300", "1e300"),
        (
            "[marks]\nrange_std = -2.5e250",
            "duration = 2.0",
            "-2.5e250",
        ),
    ] {
        let s = scenario(dir.path(), extra, |t| t.replace("duration = 2.0", to));
        let err = one_line_error(&mjslam(&["run", s.to_str().unwrap()], dir.path()));
        assert!(err.contains(shown) && err.len() < 300, "{err}");
    }

    let attribute = format!("unknown_{}", "attribute".repeat(20));
    let w = world(dir.path(), "long.xml", |t| {
        t.replacen("<geom ", &format!("<geom {attribute}=\"1\" "), 1)
    });
    let err = one_line_error(&run_world(dir.path(), &w, None));
    assert!(err.contains(&attribute) && err.contains("MuJoCo"), "{err}");
}

/// A log without `/odometry`: the replay says what is missing in a few lines (4001 warnings,
/// one a message, before) and reports no ATE computed over nothing.
#[test]
fn a_log_without_odometry_reports_absent_metrics_and_few_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.mcap");
    two_rows_log(&full);
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("no_odometry.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&cut).unwrap(),
    ))
    .unwrap();
    let mut channels = std::collections::BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/odometry" {
            continue;
        }
        let id = *channels.entry(m.channel.id).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap();
            let schema = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
            w.add_channel(
                schema,
                &m.channel.topic,
                &m.channel.message_encoding,
                &Default::default(),
            )
            .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let (stdout, stderr) = finite_success(&mjslam(&["replay", cut.to_str().unwrap()], dir.path()));
    let warnings = stderr.lines().filter(|l| l.starts_with("warning:")).count();
    assert!(
        warnings <= 5 && stderr.contains("more gaps"),
        "{warnings} warnings: {stderr}"
    );
    assert!(stdout.contains("ATE RMSE             none"), "{stdout}");
}

/// What a file claims against what it holds: a string length near 2³², a record length near
/// 2³², a chunk claiming a terabyte uncompressed. Each replay fails cleanly, in memory bounded
/// by the file, under a 2 GiB address-space limit.
#[test]
fn a_log_claiming_absurd_lengths_fails_cleanly_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("good.mcap");
    two_rows_log(&path);
    let bytes = std::fs::read(&path).unwrap();
    // The header record follows the 8-byte magic: opcode, u64 length, then the profile string's
    // u32 length.
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    let mut b = bytes.clone();
    b[8 + 1 + 8..8 + 1 + 8 + 4].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    cases.push(("header string".into(), b));
    let mut b = bytes.clone();
    b[8 + 1..8 + 1 + 8].copy_from_slice(&((1u64 << 32) - 3).to_le_bytes());
    cases.push(("header record".into(), b));
    // The first schema record (opcode 0x03) after the header: its name's length.
    let schema = (8..bytes.len())
        .find(|&i| bytes[i] == 0x03 && bytes[i + 9..i + 11] == [1, 0])
        .unwrap();
    let mut b = bytes.clone();
    b[schema + 11..schema + 15].copy_from_slice(&0xffff_ff00u32.to_le_bytes());
    cases.push(("schema name".into(), b));
    let (off, _) = chunks(&bytes)[2];
    for (field, value) in [(9 + 16, 1u64 << 40), (1, (1u64 << 32) - 1)] {
        let mut b = bytes.clone();
        b[off + field..off + field + 8].copy_from_slice(&value.to_le_bytes());
        cases.push((format!("chunk field at +{field}"), b));
    }
    let size = bytes.len() as u64;
    for (k, (what, data)) in cases.into_iter().enumerate() {
        let p = dir.path().join(format!("absurd{k}.mcap"));
        std::fs::write(&p, &data).unwrap();
        let (out, rss) = mjslam_limited(&["replay", p.to_str().unwrap()], dir.path(), 2 << 20);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            matches!(out.status.code(), Some(0 | 1)) && !stderr.contains("panicked"),
            "{what}: {:?} {stderr}",
            out.status
        );
        if out.status.code() == Some(1) {
            let err = one_line_error(&out);
            assert!(err.contains(&p.display().to_string()), "{what}: {err}");
        }
        // The bound (docs/src/limits.md): 64 MiB for the program, a chunk of up to 8 times the file.
        let bound = (64 << 20) + 8 * size;
        assert!(rss < bound, "{what}: peak RSS {} MB", rss >> 20);
        eprintln!(
            "{what}: exit {:?}, peak RSS {:.1} MB ({size} bytes)",
            out.status.code(),
            rss as f64 / 1e6
        );
    }
}
