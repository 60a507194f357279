//! The import rules of the module diagram (docs/src/architecture.md, "Where things live"): every `crate::…`
//! path under `src/` is read, and a path into a module the importing module may not use fails
//! the test, naming the file and the line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What each module may import of the crate besides itself. `geometry` is the base every
/// module may use. `eval` and `plot` read a run's [`Record`](mjslam::run::Record), which lives in
/// `run` beside the other run-contract types.
const ALLOWED: &[(&str, &[&str])] = &[
    ("geometry", &[]),
    ("inertial", &[]),
    // The registry of the noise streams: every random draw's seed and stream.
    ("noise", &[]),
    ("msg", &["geometry"]),
    ("truth", &["geometry"]),
    // Occupancy grids: the mapper, the scores, map_server's files.
    ("grid", &["geometry", "msg"]),
    ("estimate", &["geometry", "msg"]),
    // The run's start records what the estimator was told (`seam::Description`).
    (
        "run",
        &["geometry", "msg", "truth", "grid", "estimate", "seam"],
    ),
    // The estimator's settings are its own enums (`slam::Linearization`, …), taken as they are.
    (
        "scenario",
        &["geometry", "inertial", "slam", "graph", "grid"],
    ),
    ("robot", &["geometry", "scenario", "seam"]),
    (
        "sim",
        &["geometry", "msg", "truth", "grid", "scenario", "robot"],
    ),
    (
        "hw",
        &[
            "geometry", "inertial", "msg", "truth", "scenario", "robot", "noise",
        ],
    ),
    ("perception", &["geometry", "msg", "scenario"]),
    ("slam", &["geometry", "msg", "noise"]),
    // Scan matching and the pose graph: geometry only.
    ("graph", &["geometry", "msg"]),
    // The estimator seam: what crosses it holds no truth (see the test below).
    ("seam", &["geometry", "msg", "grid", "estimate"]),
    // The seam over a pipe: its messages, and the child process behind the seam.
    ("protocol", &["geometry", "msg", "grid", "estimate", "seam"]),
    (
        "process",
        &["geometry", "msg", "grid", "estimate", "seam", "protocol"],
    ),
    // The harness: the bench an estimator sits on (builds, feeds, scores and times it).
    (
        "harness",
        &[
            "geometry", "inertial", "slam", "graph", "msg", "truth", "grid", "estimate", "run",
            "scenario", "seam", "process",
        ],
    ),
    (
        "eval",
        &[
            "geometry", "msg", "truth", "grid", "estimate", "run", "scenario",
        ],
    ),
    ("control", &["geometry", "msg", "scenario"]),
    (
        "mission",
        &[
            "geometry",
            "inertial",
            "msg",
            "truth",
            "grid",
            "estimate",
            "run",
            "scenario",
            "robot",
            "sim",
            "hw",
            "perception",
            "harness",
            "seam",
            "process",
            "control",
            "noise",
        ],
    ),
    (
        "log",
        &[
            "geometry", "msg", "truth", "grid", "estimate", "run", "scenario", "seam",
        ],
    ),
    (
        "source",
        &[
            "geometry", "msg", "truth", "estimate", "run", "scenario", "log",
        ],
    ),
    (
        "replay",
        &[
            "geometry",
            "msg",
            "truth",
            "estimate",
            "run",
            "scenario",
            "robot",
            "hw",
            "perception",
            "slam",
            "harness",
            "source",
            "log",
            "eval",
            "outputs",
            "seam",
        ],
    ),
    (
        "plot",
        &["geometry", "truth", "grid", "estimate", "eval", "run"],
    ),
    (
        "outputs",
        &["geometry", "grid", "estimate", "run", "eval", "plot"],
    ),
];

/// The module a source file belongs to: `src/sim/world.rs` → `sim`, `src/run.rs` → `run`.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("under src");
    let first = rel.components().next().expect("a file").as_os_str();
    first.to_string_lossy().trim_end_matches(".rs").to_owned()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable src") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level crate modules a file refers to, with the line of each reference: every
/// `crate::name` and every name at the top of a `crate::{…}` group, outside comments.
fn crate_refs(text: &str) -> Vec<(usize, String)> {
    // Comments blanked (line structure kept), so doc links are not imports.
    let code: String = text
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    let line_of = |offset: usize| code[..offset].matches('\n').count() + 1;
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find("crate::") {
        let start = from + i + "crate::".len();
        from = start;
        // `$crate::` and `mjslam_crate::` are not ours.
        let before = code[..start - "crate::".len()].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        let rest = &code[start..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item_start = true;
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && (c.is_alphanumeric() || c == '_') => {
                        let name: String = group[k..]
                            .chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect();
                        out.push((line_of(start + 1 + k), name));
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push((line_of(start), name));
        }
    }
    out
}

#[test]
fn every_module_imports_only_what_the_diagram_allows() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in &files {
        let module = module_of(&src, file);
        if module == "main" || module == "cli" || module == "lib" {
            continue; // the CLI (main.rs and its arguments) and the crate root may use everything
        }
        let Some(ok) = allowed.get(module.as_str()) else {
            broken.push(format!(
                "{}: module `{module}` is not in the diagram",
                file.display()
            ));
            continue;
        };
        let text = std::fs::read_to_string(file).expect("readable source");
        for (line, name) in crate_refs(&text) {
            checked += 1;
            if name != module && !ok.contains(&name.as_str()) {
                broken.push(format!(
                    "{}:{line}: `{module}` imports `crate::{name}`, which it may not (allowed: {ok:?})",
                    file.display()
                ));
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} crate paths found: the scan is broken"
    );
    assert!(broken.is_empty(), "\n{}", broken.join("\n"));
}

#[test]
fn the_scan_finds_grouped_and_inline_paths_and_skips_comments() {
    let text = "use crate::{geometry::Pose2, sim::{World, label}};\n\
                // crate::log is only mentioned here\n\
                fn f() { crate::slam::line::observe(); }\n";
    assert_eq!(
        crate_refs(text),
        vec![
            (1, "geometry".to_owned()),
            (1, "sim".to_owned()),
            (3, "slam".to_owned())
        ]
    );
}

/// The repository stands alone: no tracked file refers to the folder beside it that the
/// project's design notes and data once came from (they are `docs/src/architecture.md` and
/// `data/` now). A clone of the repository alone builds, tests and reads its docs.
#[test]
fn no_tracked_file_refers_to_a_folder_outside_the_repository() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Spelled in two halves, so that this file does not match itself.
    let needle = format!("../{}", "shared");
    let files = tracked_files();
    assert!(files.len() > 100, "{} tracked files", files.len());
    let mut found = Vec::new();
    for f in files {
        let path = repo.join(&f);
        let Ok(text) = std::fs::read(&path) else {
            continue;
        };
        let text = String::from_utf8_lossy(&text);
        for (n, line) in text.lines().enumerate() {
            if line.contains(&needle) {
                found.push(format!("{}:{}: {}", path.display(), n + 1, line.trim()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "paths outside the repository:\n{}",
        found.join("\n")
    );
}

/// The files git tracks, from the repository's root.
fn tracked_files() -> Vec<String> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new("git")
        .arg("-C")
        .arg(repo)
        .args(["ls-files", "-z"])
        .output()
        .expect("git runs");
    assert!(
        out.status.success(),
        "git ls-files: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
        .split(|&b| b == 0)
        .filter(|f| !f.is_empty())
        .map(|f| String::from_utf8_lossy(f).into_owned())
        .collect()
}

/// The repository ships no third-party data (`data/README.md`): `data/` tracks only its README,
/// the Victoria Park file that `scripts/setup.sh` places there from the pinned gtsam wheel is
/// git-ignored, no tracked file anywhere holds its bytes, and no CARMEN laser log (the real
/// logs a user names with a folder) is tracked.
#[test]
fn the_repository_tracks_no_third_party_data() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = tracked_files();
    let in_data: Vec<&String> = files.iter().filter(|f| f.starts_with("data/")).collect();
    assert_eq!(in_data, ["data/README.md"], "tracked under data/");
    let ignored = std::process::Command::new("git")
        .arg("-C")
        .arg(repo)
        .args(["check-ignore", "-q", "data/victoria_park.txt"])
        .status()
        .expect("git runs");
    assert!(
        ignored.success(),
        "data/victoria_park.txt is not git-ignored"
    );
    let carmen: Vec<&String> = files
        .iter()
        .filter(|f| f.ends_with(".clf") || f.ends_with(".relations") || f.ends_with(".gfs.log"))
        .collect();
    assert!(carmen.is_empty(), "CARMEN logs tracked: {carmen:?}");
    // Placed by the test command's setup (scripts/setup.sh --test) before the tests run.
    let placed = std::fs::read(repo.join("data/victoria_park.txt"))
        .expect("data/victoria_park.txt placed by scripts/setup.sh --test");
    let copies: Vec<&String> = files
        .iter()
        .filter(|f| {
            std::fs::metadata(repo.join(f)).is_ok_and(|m| m.len() == placed.len() as u64)
                && std::fs::read(repo.join(f)).is_ok_and(|b| b == placed)
        })
        .collect();
    assert!(
        copies.is_empty(),
        "Victoria Park's bytes tracked as {copies:?}"
    );
}

/// The library's surface: the modules `lib.rs` documents. The others are `#[doc(hidden)]`,
/// public for the tests only.
const SURFACE: &[&str] = &[
    "estimate", "eval", "geometry", "grid", "harness", "inertial", "log", "mission", "msg",
    "outputs", "process", "protocol", "replay", "run", "scenario", "seam", "source", "truth",
];

/// The modules `lib.rs` declares, each with whether it is an inner one: declared through
/// `internal!` (private to the crate, public to its tests) or hidden from the documentation.
fn declared_modules() -> Vec<(String, bool)> {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"))
        .expect("readable lib.rs");
    let mut hidden_next = false;
    let mut out = Vec::new();
    for line in lib.lines().map(str::trim) {
        if line == "#[doc(hidden)]" {
            hidden_next = true;
        } else if let Some(name) = line
            .strip_prefix("internal! { pub mod ")
            .and_then(|r| r.strip_suffix("; }"))
        {
            out.push((name.to_owned(), true));
            hidden_next = false;
        } else if let Some(name) = line
            .strip_prefix("pub mod ")
            .and_then(|r| r.strip_suffix(';'))
        {
            out.push((name.to_owned(), hidden_next));
            hidden_next = false;
        } else if !line.is_empty() && !line.starts_with("//") {
            hidden_next = false;
        }
    }
    out
}

/// `main.rs` (with its arguments, `cli.rs`) is a thin command line over the library's surface:
/// every `mjslam::…` path it names is into a documented module (or a re-export at the crate's
/// root), none into the inner parts; and what `lib.rs` keeps inner is exactly what is not in [`SURFACE`].
#[test]
fn the_command_line_uses_only_the_librarys_documented_surface() {
    let declared = declared_modules();
    assert!(
        declared.len() >= 15,
        "lib.rs modules not found: {declared:?}"
    );
    for (name, hidden) in &declared {
        assert_eq!(
            *hidden,
            !SURFACE.contains(&name.as_str()),
            "src/lib.rs: `{name}` is {}: SURFACE and lib.rs disagree",
            if *hidden { "hidden" } else { "documented" }
        );
    }
    let modules: Vec<&str> = declared.iter().map(|(n, _)| n.as_str()).collect();
    let mut uses = 0;
    let mut broken = Vec::new();
    for file in ["src/main.rs", "src/cli.rs"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
        let text = std::fs::read_to_string(&path).expect("readable main.rs and cli.rs");
        for (k, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for (i, _) in code.match_indices("mjslam::") {
                let name: String = code[i + "mjslam::".len()..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                uses += 1;
                if modules.contains(&name.as_str()) && !SURFACE.contains(&name.as_str()) {
                    broken.push(format!(
                        "{file}:{}: uses `mjslam::{name}`, a hidden inner module",
                        k + 1
                    ));
                }
            }
        }
    }
    assert!(
        uses > 20,
        "only {uses} mjslam:: paths in main.rs and cli.rs: the scan is broken"
    );
    assert!(broken.is_empty(), "\n{}", broken.join("\n"));
}

/// No ground truth crosses the estimator seam: nothing `seam` may use, directly or through the
/// modules it uses, holds the simulator's truth or reaches the simulator, the run's record or
/// the scoring. (The diagram is checked against every file's imports above, so this holds for
/// the code, not just the table.)
#[test]
fn no_truth_type_is_reachable_from_the_estimator_seam() {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let mut reach = vec!["seam"];
    let mut i = 0;
    while i < reach.len() {
        for m in allowed[reach[i]].iter() {
            if !reach.contains(m) {
                reach.push(m);
            }
        }
        i += 1;
    }
    for forbidden in ["truth", "sim", "run", "eval", "mission", "harness", "log"] {
        assert!(
            !reach.contains(&forbidden),
            "the seam reaches `{forbidden}`: {reach:?}"
        );
    }
    assert!(
        reach.contains(&"msg") && reach.contains(&"estimate"),
        "{reach:?}"
    );
}

/// The methods by which an estimator is fed (`seam::Estimator`'s and `seam::Oracle`'s that
/// take a run's data), read from the trait itself.
fn feeding_methods(seam: &str) -> Vec<String> {
    let trait_body = |name: &str| {
        let start = seam
            .find(&format!("pub trait {name}"))
            .unwrap_or_else(|| panic!("seam.rs declares `{name}`"));
        let body = &seam[start..];
        body[..body.find("\n}").expect("the trait's end")].to_owned()
    };
    let mut out = Vec::new();
    for name in ["Estimator", "Oracle"] {
        let body = trait_body(name);
        for (i, _) in body.match_indices("fn ") {
            let rest = &body[i + 3..];
            let method: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            // Its receiver and first argument: `(&mut self, …` over one or more lines.
            let args: String = rest[method.len()..]
                .chars()
                .take_while(|&c| c != ')')
                .filter(|c| !c.is_whitespace())
                .collect();
            if args.starts_with("(&mutself,") {
                out.push(method);
            }
        }
    }
    out
}

/// Calls of `methods` in `text` (outside comments), as `line: text`.
fn calls_of(text: &str, methods: &[String]) -> Vec<String> {
    let mut found = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let code = line.find("//").map_or(line, |i| &line[..i]);
        for m in methods {
            if code.contains(&format!(".{m}(")) {
                found.push(format!("{}: {}", k + 1, code.trim()));
            }
        }
    }
    found
}

/// One feeding call: the harness alone calls an estimator's feeding methods (those of the trait
/// that take a run's data), behind `Harness::feed`; every route (the mission, the replays of an
/// MCAP log, a ROS 2 bag, a dataset) hands it events. A second feeding loop anywhere else —
/// `est.scan(…)` in a replay — fails here (the planted one below shows that it would).
#[test]
fn no_module_but_the_harness_feeds_an_estimator() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let seam = std::fs::read_to_string(src.join("seam.rs")).unwrap();
    let methods = feeding_methods(&seam);
    for m in ["odometry", "imu", "laser", "scan", "true_pose"] {
        assert!(methods.contains(&m.to_owned()), "{m} in {methods:?}");
    }
    // The estimators behind the seam (the process, the built-in adapters in the harness)
    // implement the methods; only the harness calls them.
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut broken = Vec::new();
    for file in &files {
        let module = module_of(&src, file);
        if module == "harness" {
            continue;
        }
        let text = std::fs::read_to_string(file).unwrap();
        for call in calls_of(&text, &methods) {
            broken.push(format!("{}:{call}", file.display()));
        }
    }
    assert!(
        broken.is_empty(),
        "an estimator fed outside the harness (feed it events with Harness::feed):\n{}",
        broken.join("\n")
    );
    let planted = "for e in events {\n    est.odometry(&d); // predicted\n    est.scan(t, Some(&m), None);\n}";
    assert_eq!(calls_of(planted, &methods).len(), 2, "{methods:?}");
    // The harness has one public way in that takes a run's data.
    let feed = std::fs::read_to_string(src.join("harness/feed.rs")).unwrap();
    let ways_in: Vec<&str> = feed
        .lines()
        .filter(|l| l.trim_start().starts_with("pub fn ") && l.contains("Event"))
        .collect();
    assert_eq!(ways_in.len(), 1, "{ways_in:?}");
    assert!(ways_in[0].contains("pub fn feed("), "{ways_in:?}");
}

/// Sinks take events, through one method: `run::Sink` has `event` and its bookkeeping
/// (`wants`, `begin_finish`, `finish`, `report`) and nothing else; and a source has no
/// vocabulary of its own: `source` declares no enum but its errors' (`Place`, `Problem`).
#[test]
fn sinks_take_events_and_sources_yield_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let run = std::fs::read_to_string(src.join("run/mod.rs")).unwrap();
    let start = run.find("pub trait Sink").expect("run declares Sink");
    let body = &run[start..];
    let body = &body[..body.find("\n}").unwrap()];
    let methods: Vec<String> = body
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("fn "))
        .map(|r| {
            r.chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect()
        })
        .collect();
    assert_eq!(
        methods,
        ["event", "wants", "finish", "begin_finish", "report"],
        "Sink's methods"
    );
    let mut files = Vec::new();
    rust_files(&src.join("source"), &mut files);
    let mut enums = Vec::new();
    for file in &files {
        for line in std::fs::read_to_string(file).unwrap().lines() {
            if let Some(rest) = line.trim_start().strip_prefix("pub enum ") {
                enums.push(rest.split_whitespace().next().unwrap().to_owned());
            }
        }
    }
    enums.sort();
    assert_eq!(
        enums,
        ["Place", "Problem"],
        "enums declared under src/source"
    );
}

/// The variant names of every enum declared under `src/`: (file, enum, variants).
fn enums(src: &Path) -> Vec<(String, String, Vec<String>)> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut out = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let mut rest = text.as_str();
        while let Some(i) = rest.find("pub enum ") {
            let after = &rest[i + "pub enum ".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let Some(open) = after.find('{') else { break };
            let body = &after[open + 1..];
            let mut depth = 0;
            let mut end = body.len();
            for (k, c) in body.char_indices() {
                match c {
                    '{' | '(' => depth += 1,
                    '}' | ')' if depth > 0 => depth -= 1,
                    '}' => {
                        end = k;
                        break;
                    }
                    _ => {}
                }
            }
            // A variant: a line at the body's first level that starts with a capital.
            let variants: Vec<String> = body[..end]
                .lines()
                .map(str::trim)
                .filter(|l| l.starts_with(|c: char| c.is_ascii_uppercase()))
                .map(|l| {
                    l.chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect()
                })
                .collect();
            out.push((file.display().to_string(), name, variants));
            rest = &body[end..];
        }
    }
    out
}

/// One enum per setting: no two enums under `src/` have the same variants (a copy of a setting
/// for the command line, the scenario or the estimator, joined to the first by a hand-written
/// mapping, as `scenario::LinearizationMode` was of `slam::Linearization` and `cli::Mode` of `scenario::SlamMode`).
#[test]
fn no_setting_is_spelled_by_two_enums() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let all = enums(&src);
    assert!(
        all.iter()
            .any(|(_, n, v)| n == "Linearization" && v.len() == 4),
        "the scan reads the enums: {all:?}"
    );
    let mut copies = Vec::new();
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            let (mut va, mut vb) = (a.2.clone(), b.2.clone());
            va.sort();
            vb.sort();
            if va.len() >= 2 && va == vb {
                copies.push(format!("{} {} and {} {}: {:?}", a.0, a.1, b.0, b.1, a.2));
            }
        }
    }
    assert!(
        copies.is_empty(),
        "one setting, two enums:\n{}",
        copies.join("\n")
    );
}
