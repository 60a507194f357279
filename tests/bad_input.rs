//! Bad input, signals and corrupt logs: each case once made `mjslam` panic, exit 0 with NaN,
//! exhaust memory, hang, lose its log or print MuJoCo's own multi-line messages. Every one now
//! ends in success with finite output, or in one error line with exit status 1.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mjslam::log::mcap::McapSink;
use mjslam::mission::Mission;
use mjslam::run::{NoSink, RunStart, Sink};
use mjslam::scenario::Gate;

fn mjslam(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mjslam"))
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
    let out = mjslam(&["run", path.to_str().unwrap()], dir.path());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("route not finished"), "{stdout}");
    assert!(
        !stdout.contains("NaN") && !stdout.contains("inf"),
        "{stdout}"
    );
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
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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

fn replay(path: &Path) -> anyhow::Result<mjslam::log::replay::Replay> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    mjslam::log::replay::replay(path, None, &mut NoSink, &stop)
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
    sink.start(&RunStart {
        scenario_toml: s.to_toml(&loaded.path).unwrap(),
        scenario_path: "forged.toml".into(),
        start: Default::default(),
        sensor: Default::default(),
        truth: Default::default(),
        encoders: Vec::new(),
    });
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
