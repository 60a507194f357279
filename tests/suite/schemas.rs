//! The process protocol's and the scenario file's JSON Schemas (`schemas/`) are the ones the Rust
//! types give today, every shipped scenario validates against its schema, and the Python
//! estimator package (python/) passes its own tests, among them that what it writes validates
//! against the protocol's schemas. Regenerate the files after changing the protocol's or the
//! scenario's types: `MJSLAM_WRITE_SCHEMAS=1 cargo test --test suite schemas::`.

use crate::common;

use mjslam::protocol::{FromEstimator, ToEstimator};

fn generated() -> Vec<(&'static str, String)> {
    let pretty = |s: schemars::Schema| serde_json::to_string_pretty(&s).unwrap() + "\n";
    vec![
        (
            "schemas/to_estimator.schema.json",
            pretty(schemars::schema_for!(ToEstimator)),
        ),
        (
            "schemas/from_estimator.schema.json",
            pretty(schemars::schema_for!(FromEstimator)),
        ),
        // A scenario file's schema, for editors that check TOML against one (and the source
        // of docs/src/scenarios/reference.md, tests/suite/docs.rs).
        (
            "schemas/scenario.schema.json",
            pretty(schemars::schema_for!(mjslam::scenario::Scenario)),
        ),
    ]
}

#[test]
fn the_committed_schemas_are_the_generated_ones() {
    for (path, text) in generated() {
        common::assert_generated(
            path,
            &text,
            "MJSLAM_WRITE_SCHEMAS",
            "cargo test --test suite schemas::",
        );
    }
}

#[test]
fn the_python_package_passes_its_tests() {
    let o = std::process::Command::new(common::venv("python"))
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .current_dir(common::repo())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "pytest: {out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The count could fail: every test ran (eight of the package, one smoke test of the pinned
    // GTSAM with the pinned numpy, python/tests/test_gtsam.py).
    assert!(out.contains("9 passed"), "{out}");
}

/// The scenario schema says what the parser accepts: every shipped scenario validates against it
/// with the PyPI `jsonschema` (TOML read by Python's `tomllib`), and a scenario with a key the
/// parser refuses or a value of the wrong type does not.
#[test]
fn the_shipped_scenarios_validate_against_the_scenario_schema() {
    let script = r#"
import glob, json, sys, tomllib, jsonschema
schema = json.load(open("schemas/scenario.schema.json"))
v = jsonschema.Draft202012Validator(schema)
files = sorted(glob.glob("scenarios/*.toml"))
bad = [(f, e.message) for f in files for e in v.iter_errors(tomllib.load(open(f, "rb")))]
base = tomllib.load(open("scenarios/office.toml", "rb"))
typo = dict(base, lidar=dict(base.get("lidar", {}), rat=10))
wrong = dict(base, duration="long")
print(json.dumps({"files": len(files), "bad": bad,
                  "typo": len(list(v.iter_errors(typo))), "wrong": len(list(v.iter_errors(wrong)))}))
"#;
    let o = std::process::Command::new(common::venv("python"))
        .args(["-c", script])
        .current_dir(common::repo())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r["files"].as_u64().unwrap() >= 15, "{r}");
    assert_eq!(r["bad"], serde_json::json!([]), "{r}");
    assert!(
        r["typo"].as_u64().unwrap() >= 1,
        "an unknown key passed: {r}"
    );
    assert!(
        r["wrong"].as_u64().unwrap() >= 1,
        "a string duration passed: {r}"
    );
}
