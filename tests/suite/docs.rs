//! The documentation cannot silently rot (issue "A README for users, a book for the rest",
//! item 4, its first part): every relative link and image in README.md and docs/ resolves to
//! a file of the repository. Links are found by a Markdown parser (pulldown-cmark), not by a
//! pattern, so code blocks and inline code are not taken for links.

use crate::common;

use std::path::{Path, PathBuf};

/// Every Markdown file the check covers: README.md, the Python package's and the data's, and
/// docs/**/*.md.
fn documents() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let repo = common::repo();
    let mut out = vec![
        repo.join("README.md"),
        repo.join("python/README.md"),
        repo.join("data/README.md"),
    ];
    walk(&repo.join("docs"), &mut out);
    out.sort();
    out
}

/// The ids mdBook gives a page's headings (and a forge's Markdown, for these pages alike): the
/// heading's text lower-cased, spaces as `-`, only letters, digits, `_` and `-` kept; a repeated
/// id gets `-1`, `-2`, ….
fn heading_ids(text: &str) -> Vec<String> {
    use pulldown_cmark::{Event, Parser, Tag, TagEnd};
    let mut ids: Vec<String> = Vec::new();
    let mut current: Option<String> = None;
    for event in Parser::new(text) {
        match event {
            Event::Start(Tag::Heading { .. }) => current = Some(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(c) = current.as_mut() {
                    c.push_str(&t);
                }
            }
            Event::End(TagEnd::Heading(_)) => {
                let heading = current.take().unwrap_or_default();
                let base: String = heading
                    .trim()
                    .to_lowercase()
                    .chars()
                    .filter_map(|c| match c {
                        ' ' => Some('-'),
                        c if c.is_alphanumeric() || c == '_' || c == '-' => Some(c),
                        _ => None,
                    })
                    .collect();
                let n = ids
                    .iter()
                    .filter(|i| {
                        **i == base
                            || i.strip_prefix(&format!("{base}-"))
                                .is_some_and(|r| r.parse::<u32>().is_ok())
                    })
                    .count();
                ids.push(if n == 0 { base } else { format!("{base}-{n}") });
            }
            _ => {}
        }
    }
    ids
}

/// The book's source folder (`…/docs/src`) if `file` is one of its pages.
fn book_of(file: &Path) -> Option<PathBuf> {
    let dir = file.parent()?.canonicalize().ok()?;
    dir.ancestors()
        .find(|a| a.ends_with("docs/src"))
        .map(Path::to_path_buf)
}

/// The relative links and images of `text` (a document at `file`) that name no existing file,
/// as "file: target" lines. External links (a scheme), mail and in-page anchors are not
/// checked; a link's own anchor is dropped before the file is looked for.
fn broken(file: &Path, text: &str) -> Vec<String> {
    use pulldown_cmark::{Event, Parser, Tag};
    let mut out = Vec::new();
    for event in Parser::new(text) {
        let target = match event {
            Event::Start(Tag::Link { dest_url, .. }) => dest_url,
            Event::Start(Tag::Image { dest_url, .. }) => dest_url,
            _ => continue,
        };
        let t = target.as_ref();
        if t.is_empty() || t.contains("://") || t.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = match t.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (t, None),
        };
        let full = if path.is_empty() {
            file.to_path_buf()
        } else {
            file.parent().unwrap().join(path)
        };
        if path.is_empty() && !full.exists() {
            continue; // a page under test that is not on disk: its own anchors are not checked
        }
        if !full.exists() {
            out.push(format!("{}: {t}", file.display()));
        } else if let Some(a) = anchor
            && full.extension().is_some_and(|x| x == "md")
            && !heading_ids(&if path.is_empty() {
                text.to_string()
            } else {
                std::fs::read_to_string(&full).unwrap()
            })
            .iter()
            .any(|id| id == a)
        {
            out.push(format!("{}: {t} (no such heading)", file.display()));
        } else if let Some(book) = book_of(file)
            && !full.canonicalize().unwrap().starts_with(&book)
        {
            // The rendered book has only docs/src: a link out of it is broken there.
            out.push(format!(
                "{}: {t} (outside the book's docs/src)",
                file.display()
            ));
        }
    }
    out
}

#[test]
fn every_relative_link_and_image_in_the_docs_resolves() {
    let docs = documents();
    assert!(docs.len() >= 10, "{docs:?}");
    let mut links = 0;
    let mut bad = Vec::new();
    for d in &docs {
        let text = std::fs::read_to_string(d).unwrap();
        links += pulldown_cmark::Parser::new(&text)
            .filter(|e| {
                matches!(
                    e,
                    pulldown_cmark::Event::Start(
                        pulldown_cmark::Tag::Link { .. } | pulldown_cmark::Tag::Image { .. }
                    )
                )
            })
            .count();
        bad.extend(broken(d, &text));
    }
    assert!(
        links > 30,
        "only {links} links found: is the parser seeing them?"
    );
    assert!(
        bad.is_empty(),
        "links that resolve to no file:\n{}",
        bad.join("\n")
    );
}

/// The check fails where it should: a broken link and a broken image are reported, a good
/// link, an external one, an anchor and a link-like text in code are not.
#[test]
fn the_link_check_reports_a_broken_link_and_image_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("doc.md");
    std::fs::write(
        dir.path().join("there.md"),
        "# Top\n\n## The lab's χ² study\n\n## `[slam]`\n",
    )
    .unwrap();
    let text = "# Top\n\n[ok](there.md#the-labs-χ²-study) [table](there.md#slam) [gone](missing.md) \
                ![img](figures/none.png) [web](https://example.org/x) [here](#top) \
                [no heading](there.md#nowhere)\n\n`[code](nowhere.md)`\n\n\
                ```\n[block](nowhere.md)\n```\n";
    std::fs::write(&file, text).unwrap();
    let bad = broken(&file, text);
    assert_eq!(bad.len(), 3, "{bad:?}");
    assert!(bad[0].ends_with("missing.md") && bad[1].ends_with("figures/none.png"));
    assert!(
        bad[2].contains("there.md#nowhere (no such heading)"),
        "{bad:?}"
    );
    assert_eq!(
        heading_ids("# A b\n## A b\n## `x`: y's\n"),
        ["a-b", "a-b-1", "x-ys"]
    );
    // A book page's link out of docs/src is broken in the rendered book.
    let book = dir.path().join("docs/src");
    std::fs::create_dir_all(&book).unwrap();
    std::fs::write(book.join("page.md"), "x").unwrap();
    let bad = broken(&book.join("ch.md"), "[in](page.md) [out](../../there.md)");
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(bad[0].contains("outside the book"), "{bad:?}");
}

/// The scenario reference (docs/src/scenarios/reference.md): every key of a scenario file with
/// its type, default and description, rendered from the JSON Schema that schemars derives from
/// the scenario's types (their doc comments are the descriptions, their `Default`s the
/// defaults), so the page cannot drift from the parser. Regenerate it after changing
/// `src/scenario/`: `MJSLAM_WRITE_DOCS=1 cargo test --test suite docs::`.
mod reference {
    use serde_json::{Map, Value};

    const INTRO: &str = "\
<!-- Generated from the scenario types (src/scenario/) by tests/suite/docs.rs: do not edit. -->
<!-- Regenerate: MJSLAM_WRITE_DOCS=1 cargo test --test suite docs:: -->

# Scenario reference

Every key a scenario file may hold, table by table, with its type, its default and what it
means, generated from the types the parser reads (`src/scenario/`)
so that it cannot drift from them. A file names only what it changes; an unknown key is an
error, and so is a value outside its range (the ranges are in the parser's messages and in the
module documentation of `src/scenario/mod.rs`). Relative paths are the scenario file's folder's.
The same schema as a file for editors that check TOML against one (Taplo, Even Better TOML):
`schemas/scenario.schema.json`.
";

    /// Markdown of a doc comment: one line, rustdoc's intra-doc brackets dropped, pipes
    /// escaped for a table cell.
    fn text(s: &str) -> String {
        let one = s.split_whitespace().collect::<Vec<_>>().join(" ");
        let mut out = String::new();
        let mut rest = one.as_str();
        // [`X`] and [`X`](path) become `X`.
        while let Some(i) = rest.find("[`") {
            out.push_str(&rest[..i]);
            let after = &rest[i + 1..];
            match after.find("`]") {
                Some(j) => {
                    out.push_str(&after[..j + 1]);
                    rest = &after[j + 2..];
                    if rest.starts_with('(')
                        && let Some(k) = rest.find(')')
                    {
                        rest = &rest[k + 1..];
                    }
                }
                None => {
                    out.push_str("[`");
                    rest = after.get(1..).unwrap_or_default();
                }
            }
        }
        out.push_str(rest);
        out.replace('|', "\\|")
    }

    fn description(v: &Value) -> String {
        v.get("description")
            .and_then(Value::as_str)
            .map(text)
            .unwrap_or_default()
    }

    /// The definition a `$ref` (or an `anyOf` of a `$ref` and null) names.
    fn target(v: &Value) -> Option<&str> {
        if let Some(r) = v.get("$ref").and_then(Value::as_str) {
            return r.strip_prefix("#/$defs/");
        }
        v.get("anyOf")?.as_array()?.iter().find_map(target)
    }

    fn is_table(defs: &Map<String, Value>, name: &str) -> bool {
        defs[name].get("properties").is_some()
    }

    fn toml(v: &Value) -> String {
        match v {
            Value::Null => "none".into(),
            Value::String(s) => format!("`\"{s}\"`"),
            Value::Object(m) => {
                let inner: Vec<String> = m
                    .iter()
                    .map(|(k, v)| format!("{k} = {}", toml(v).trim_matches('`')))
                    .collect();
                format!("`{{ {} }}`", inner.join(", "))
            }
            Value::Array(a) => {
                let items: Vec<String> = a
                    .iter()
                    .map(|v| toml(v).trim_matches('`').to_string())
                    .collect();
                format!("`[{}]`", items.join(", "))
            }
            other => format!("`{other}`"),
        }
    }

    /// One alternative of a `oneOf` as a file writes it: a constant, a list of constants
    /// (joined by `sep`) or a one-key table.
    fn alternative(defs: &Map<String, Value>, a: &Value, sep: &str) -> Option<String> {
        if let Some(c) = a.get("const") {
            Some(format!("`{c}`"))
        } else if let Some(e) = a.get("enum").and_then(Value::as_array) {
            Some(
                e.iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(sep),
            )
        } else {
            let (k, t) = a.get("properties")?.as_object()?.iter().next()?;
            Some(format!("`{{ {k} = {} }}`", kind(defs, t)))
        }
    }

    /// A value's type as a reader writes it in TOML.
    fn kind(defs: &Map<String, Value>, v: &Value) -> String {
        if let Some(name) = target(v) {
            let d = &defs[name];
            if is_table(defs, name) {
                return format!("table ({})", name);
            }
            if let Some(alts) = d.get("oneOf").and_then(Value::as_array) {
                let forms: Vec<String> = alts
                    .iter()
                    .map(|a| alternative(defs, a, " \\| ").unwrap_or_else(|| "?".into()))
                    .collect();
                return forms.join(" \\| ");
            }
            if let Some(e) = d.get("enum").and_then(Value::as_array) {
                return e
                    .iter()
                    .map(|c| format!("`{c}`"))
                    .collect::<Vec<_>>()
                    .join(" \\| ");
            }
        }
        let types: Vec<&str> = match v.get("type") {
            Some(Value::String(t)) => vec![t.as_str()],
            Some(Value::Array(a)) => a.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let main = types.iter().find(|t| **t != "null").copied().unwrap_or("?");
        match main {
            "array" => {
                let item = v.get("items").map(|i| kind(defs, i)).unwrap_or_default();
                match (v.get("minItems"), v.get("maxItems")) {
                    (Some(a), Some(b)) if a == b => format!("[{item}; {a}]"),
                    _ => format!("array of {item}"),
                }
            }
            "boolean" => "bool".into(),
            "integer" => "integer".into(),
            "number" => "number".into(),
            "string" => "string".into(),
            other => other.into(),
        }
    }

    /// One table's section, then its sub-tables' in key order.
    fn section(
        defs: &Map<String, Value>,
        path: &str,
        heading: &str,
        def: &Value,
        out: &mut String,
    ) {
        let props = def["properties"].as_object().unwrap();
        let required: Vec<&str> = def
            .get("required")
            .and_then(Value::as_array)
            .map(|r| r.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        out.push_str(&format!("\n## {heading}\n\n"));
        let about = description(def);
        if !about.is_empty() {
            out.push_str(&about);
            out.push_str("\n\n");
        }
        out.push_str("| key | type | default | what |\n|---|---|---|---|\n");
        let mut tables = Vec::new();
        let mut values = Vec::new();
        for (key, p) in props {
            let default = if required.contains(&key.as_str()) {
                "required".to_string()
            } else {
                match p.get("default") {
                    Some(Value::Object(_)) if target(p).is_some_and(|n| is_table(defs, n)) => {
                        "(its table's)".into()
                    }
                    Some(d) => toml(d),
                    None => "none".into(),
                }
            };
            let ty = match target(p) {
                Some(name) if is_table(defs, name) => {
                    let sub = if path.is_empty() {
                        key.clone()
                    } else {
                        format!("{path}.{key}")
                    };
                    // A `$ref` (or an optional one) names one table; arrays of tables are
                    // the `items` arm below.
                    tables.push((sub.clone(), name.to_string(), false));
                    let h = format!("[{sub}]");
                    format!("table [`{h}`](#{})", anchor(&h))
                }
                Some(name) => {
                    if defs[name].get("oneOf").is_some_and(|a| {
                        a.as_array()
                            .unwrap()
                            .iter()
                            .any(|x| x.get("description").is_some())
                    }) {
                        values.push((key.clone(), name.to_string()));
                    }
                    kind(defs, p)
                }
                None => match p.get("items").and_then(target) {
                    Some(name) if is_table(defs, name) => {
                        let sub = if path.is_empty() {
                            key.clone()
                        } else {
                            format!("{path}.{key}")
                        };
                        tables.push((sub.clone(), name.to_string(), true));
                        let h = format!("[[{sub}]]");
                        format!("tables [`{h}`](#{})", anchor(&h))
                    }
                    _ => kind(defs, p),
                },
            };
            out.push_str(&format!(
                "| `{key}` | {ty} | {default} | {} |\n",
                description(p)
            ));
        }
        for (key, name) in values {
            out.push_str(&format!("\n`{key}`:\n\n"));
            for alt in defs[&name]["oneOf"].as_array().unwrap() {
                let Some(shown) = alternative(defs, alt, ", ") else {
                    continue;
                };
                out.push_str(&format!("- {shown}: {}\n", description(alt)));
            }
        }
        for (sub, name, array) in tables {
            let h = if array {
                format!("[[{sub}]]")
            } else {
                format!("[{sub}]")
            };
            section(defs, &sub, &format!("`{h}`"), &defs[&name], out);
        }
    }

    /// The anchor mdBook gives a heading of inline code `h`.
    fn anchor(h: &str) -> String {
        h.chars()
            .filter(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | ' '))
            .map(|c| if c == ' ' { '-' } else { c })
            .collect::<String>()
            .to_lowercase()
    }

    pub fn markdown() -> String {
        let schema =
            serde_json::to_value(schemars::schema_for!(mjslam::scenario::Scenario)).unwrap();
        let defs = schema["$defs"].as_object().unwrap();
        let mut out = String::from(INTRO);
        section(defs, "", "The file's top level", &schema, &mut out);
        out
    }
}

const REFERENCE: &str = "docs/src/scenarios/reference.md";

#[test]
fn the_scenario_reference_is_what_the_types_give() {
    common::assert_generated(
        REFERENCE,
        &reference::markdown(),
        "MJSLAM_WRITE_DOCS",
        "cargo test --test suite docs::",
    );
}

/// The command line's own parser, the binary's `src/cli.rs` (the same clap types).
#[allow(dead_code, unreachable_pub)]
#[path = "../../src/cli.rs"]
mod cli;

/// The `mjslam …` command lines of a document: each line of a code block that starts with
/// `mjslam ` or `scripts/dev mjslam ` (a trailing `# comment` and `\` continuations handled),
/// whole commands to be parsed (`true`), and each inline code span that does, a piece of prose
/// whose subcommand and flags are checked (`false`). Each as (line number, the words after
/// `mjslam`, whole).
fn command_lines(text: &str) -> Vec<(usize, String, bool)> {
    use pulldown_cmark::{CodeBlockKind, Event, Parser, Tag, TagEnd};
    let line_of = |offset: usize| text[..offset].matches('\n').count() + 1;
    let command = |s: &str| -> Option<String> {
        let s = s.trim().trim_start_matches("$ ");
        let s = s.strip_prefix("scripts/dev ").unwrap_or(s);
        let rest = s.strip_prefix("mjslam ")?;
        // A `#` that starts a shell comment (after a space, outside quotes: none here quote one).
        let rest = match rest.find(" #") {
            Some(i) => &rest[..i],
            None => rest,
        };
        Some(rest.trim().to_string())
    };
    let mut out = Vec::new();
    let mut in_block = false;
    let mut shell = false;
    for (event, range) in Parser::new(text).into_offset_iter() {
        match event {
            Event::Start(Tag::CodeBlock(kind)) => {
                in_block = true;
                shell = match kind {
                    CodeBlockKind::Fenced(lang) => {
                        matches!(lang.as_ref(), "" | "sh" | "bash" | "shell" | "console")
                    }
                    CodeBlockKind::Indented => true,
                };
            }
            Event::End(TagEnd::CodeBlock) => in_block = false,
            Event::Text(t) if in_block && shell => {
                let first = line_of(range.start);
                let joined = t.replace("\\\n", " ");
                for (n, l) in (first..).zip(joined.lines()) {
                    if let Some(c) = command(l) {
                        out.push((n, c, true));
                    }
                }
            }
            Event::Code(c) if !in_block => {
                if let Some(cmd) = command(&c) {
                    out.push((line_of(range.start), cmd, false));
                }
            }
            _ => {}
        }
    }
    out
}

/// Why `mjslam ARGS` does not parse with today's CLI, if it does not: a whole command line is
/// parsed; of a piece of prose (`mjslam run … --mode localization`, placeholders and all) the
/// subcommand must exist and each `--flag` be one of its options.
fn parse_error(args: &str, whole: bool) -> Option<String> {
    use clap::{CommandFactory, Parser};
    let words = match shlex::split(args) {
        Some(w) => w,
        None => return Some("unbalanced quotes".into()),
    };
    if !whole {
        // `mjslam …`, `mjslam ARGS`: the command line in general, no subcommand named.
        if words
            .first()
            .is_none_or(|w| !w.chars().any(|c| c.is_ascii_lowercase()))
        {
            return None;
        }
        let root = cli::Cli::command();
        let first = words.first().map(String::as_str).unwrap_or_default();
        let mut cmd = if first.starts_with('-') {
            root.clone() // `mjslam --help`: the flags of the command line itself
        } else {
            match root.find_subcommand(first) {
                Some(c) => c.clone(),
                None => return Some(format!("no subcommand {first:?}")),
            }
        };
        if let Some(sub) = words.get(1).and_then(|w| cmd.find_subcommand(w)) {
            cmd = sub.clone();
        }
        let longs: Vec<String> = cmd
            .get_arguments()
            .filter_map(|a| a.get_long().map(str::to_string))
            .chain(["help".to_string(), "version".to_string()])
            .collect();
        for w in &words {
            if let Some(flag) = w.strip_prefix("--") {
                let flag = flag.split('=').next().unwrap_or_default();
                if !flag.is_empty() && !longs.iter().any(|l| l == flag) {
                    return Some(format!("`{}` has no flag --{flag}", cmd.get_name()));
                }
            }
        }
        return None;
    }
    let argv = std::iter::once("mjslam".to_string()).chain(words);
    match cli::Cli::try_parse_from(argv) {
        Ok(_) => None,
        Err(e)
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) =>
        {
            None
        }
        Err(e) => Some(e.to_string().lines().next().unwrap_or_default().to_string()),
    }
}

/// Every `mjslam …` line in README.md and docs/ parses with the current command line (clap's
/// `try_parse_from` on the binary's own argument types): a flag renamed or removed, or a
/// subcommand gone, fails here, naming the document and the line.
#[test]
fn every_mjslam_command_in_the_docs_parses_with_the_current_cli() {
    let mut checked = 0;
    let mut bad = Vec::new();
    for d in documents() {
        let text = std::fs::read_to_string(&d).unwrap();
        for (line, args, whole) in command_lines(&text) {
            checked += 1;
            if let Some(e) = parse_error(&args, whole) {
                bad.push(format!("{}:{line}: mjslam {args}\n    {e}", d.display()));
            }
        }
    }
    assert!(
        checked >= 20,
        "only {checked} command lines found: is the scan seeing them?"
    );
    assert!(
        bad.is_empty(),
        "command lines the CLI does not take:\n{}",
        bad.join("\n")
    );
}

/// The check fails where it should: a removed flag in prose, a bad value and an unknown
/// subcommand in a code block are reported; a good line with a comment and a continuation, and
/// a synopsis in prose, are not.
#[test]
fn the_command_check_reports_a_removed_flag_and_nothing_else() {
    let text = "Run `mjslam run SCENARIO --no-such-flag` or `mjslam eval … [--runs N]`.\n\n\
                ```sh\nscripts/dev mjslam run scenarios/office.toml --seed 7 \\\n    \
                --duration 60  # fine\nmjslam run x.toml --seed seven\nmjslam frobnicate x\n```\n";
    let lines = command_lines(text);
    assert_eq!(lines.len(), 5, "{lines:?}");
    let bad: Vec<_> = lines
        .iter()
        .filter_map(|(n, a, w)| parse_error(a, *w).map(|e| (*n, e)))
        .collect();
    assert_eq!(bad.len(), 3, "{bad:?}");
    assert!(bad[0].1.contains("--no-such-flag"), "{bad:?}");
    assert!(bad[1].1.contains("seven"), "{bad:?}");
    assert!(bad[2].1.contains("frobnicate"), "{bad:?}");
}

/// The repository paths a document names in code (inline or in a block): every word that
/// starts with one of the repository's folders (`scenarios/`, `models/`, `data/`, …), trailing
/// punctuation dropped; words with a pattern in them (`*`, `{a,b}`, `<name>`, `…`) are not paths.
/// Each as (line number, path).
fn named_paths(text: &str) -> Vec<(usize, String)> {
    use pulldown_cmark::{Event, Parser};
    const ROOTS: &[&str] = &[
        "scenarios/",
        "models/",
        "data/",
        "examples/",
        "scripts/",
        "schemas/",
        "python/",
        "src/",
        "tests/",
        "benches/",
        "docs/",
        "vendor/",
        ".ci/",
    ];
    let line_of = |offset: usize| text[..offset].matches('\n').count() + 1;
    let mut out = Vec::new();
    let mut in_block = false;
    for (event, range) in Parser::new(text).into_offset_iter() {
        let (code, first) = match event {
            Event::Start(pulldown_cmark::Tag::CodeBlock(_)) => {
                in_block = true;
                continue;
            }
            Event::End(pulldown_cmark::TagEnd::CodeBlock) => {
                in_block = false;
                continue;
            }
            Event::Text(t) if in_block => (t, line_of(range.start)),
            Event::Code(c) => (c, line_of(range.start)),
            _ => continue,
        };
        for (k, l) in code.lines().enumerate() {
            for w in
                l.split(|c: char| c.is_whitespace() || matches!(c, '"' | '\'' | '`' | '(' | '='))
            {
                let w = w.trim_end_matches([',', '.', ';', ':', ')', ']']);
                let w = w.strip_prefix("./").unwrap_or(w);
                if !ROOTS.iter().any(|r| w.starts_with(r))
                    || w.contains(['*', '{', '<', '…', '$', '|', '['])
                {
                    continue;
                }
                out.push((first + k, w.to_string()));
            }
        }
    }
    out
}

/// Every scenario, model, data file, script, example or source path the docs name in code
/// exists (from the repository's root, or from the document's folder).
#[test]
fn every_repository_path_the_docs_name_exists() {
    let repo = common::repo();
    let mut checked = 0;
    let mut bad = Vec::new();
    for d in documents() {
        let text = std::fs::read_to_string(&d).unwrap();
        for (line, path) in named_paths(&text) {
            checked += 1;
            if !repo.join(&path).exists() && !d.parent().unwrap().join(&path).exists() {
                bad.push(format!("{}:{line}: {path}", d.display()));
            }
        }
    }
    assert!(
        checked >= 50,
        "only {checked} paths found: is the scan seeing them?"
    );
    assert!(
        bad.is_empty(),
        "paths that name no file:\n{}",
        bad.join("\n")
    );
}

/// The path check fails where it should: a missing scenario in a code block and a missing
/// model in inline code are reported; an existing path, an output folder and a pattern are not.
#[test]
fn the_path_check_reports_a_missing_path_and_nothing_else() {
    let text = "See `models/worlds/nowhere.xml` and `scenarios/office.toml`, `scenarios/*.toml`.\n\n\
                ```sh\nmjslam run scenarios/gone.toml --out out/x\n```\n";
    let paths: Vec<String> = named_paths(text).into_iter().map(|(_, p)| p).collect();
    assert_eq!(
        paths,
        [
            "models/worlds/nowhere.xml",
            "scenarios/office.toml",
            "scenarios/gone.toml"
        ]
    );
    let missing: Vec<_> = paths
        .iter()
        .filter(|p| !common::repo().join(p).exists())
        .collect();
    assert_eq!(
        missing,
        ["models/worlds/nowhere.xml", "scenarios/gone.toml"]
    );
}

/// The first Markdown table of a source file's module documentation (`//! |` lines), with
/// rustdoc's intra-doc brackets dropped: what a book page shows between
/// `<!-- generated from PATH … -->` and `<!-- end generated -->`.
fn module_table(source: &str) -> String {
    let mut out = String::new();
    let mut started = false;
    for line in source.lines() {
        match line.strip_prefix("//! ") {
            Some(l) if l.starts_with('|') => {
                started = true;
                out.push_str(&l.replace("[`", "`").replace("`]", "`"));
                out.push('\n');
            }
            _ if started => break,
            _ => {}
        }
    }
    out
}

/// `text` with every generated block filled from its source (`repo`-relative), and the
/// sources it names.
fn fill_generated(text: &str, repo: &Path) -> (String, Vec<String>) {
    const OPEN: &str = "<!-- generated from ";
    const CLOSE: &str = "<!-- end generated -->";
    let mut out = String::new();
    let mut sources = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(OPEN) {
        let head_end = i + rest[i..].find("-->").expect("an unclosed marker") + 3;
        let source = rest[i + OPEN.len()..head_end]
            .split([':', ' '])
            .next()
            .unwrap()
            .to_string();
        let close = head_end
            + rest[head_end..]
                .find(CLOSE)
                .expect("no end of a generated block");
        let table = module_table(&std::fs::read_to_string(repo.join(&source)).unwrap());
        assert!(
            !table.is_empty(),
            "{source}: no table in its module documentation"
        );
        out.push_str(&rest[..head_end]);
        out.push('\n');
        out.push_str(&table);
        sources.push(source);
        rest = &rest[close..];
    }
    out.push_str(rest);
    (out, sources)
}

/// The book's tables of log topics and recording entities are the logging modules' own
/// (`src/log/mcap.rs`, `src/log/ros2/mod.rs`, `src/log/rrd/mod.rs`): a topic added to the code's
/// table and not to the book fails here. `MJSLAM_WRITE_DOCS=1` rewrites the blocks.
#[test]
fn the_books_generated_tables_are_the_sources_own() {
    let repo = common::repo();
    let mut found = Vec::new();
    let mut stale = Vec::new();
    for d in documents() {
        let text = std::fs::read_to_string(&d).unwrap();
        let (filled, sources) = fill_generated(&text, &repo);
        if sources.is_empty() {
            continue;
        }
        if std::env::var_os("MJSLAM_WRITE_DOCS").is_some() && filled != text {
            std::fs::write(&d, &filled).unwrap();
        } else if filled != text {
            stale.push(format!("{} (from {})", d.display(), sources.join(", ")));
        }
        found.extend(sources);
    }
    for s in [
        "src/log/mcap.rs",
        "src/log/ros2/mod.rs",
        "src/log/rrd/mod.rs",
    ] {
        assert!(
            found.iter().any(|f| f == s),
            "no generated block from {s}: {found:?}"
        );
    }
    assert!(
        stale.is_empty(),
        "generated blocks not what their sources say (MJSLAM_WRITE_DOCS=1 cargo test --test \
         suite docs:: rewrites them):\n{}",
        stale.join("\n")
    );
}

/// A generated block goes stale when its source's table changes, and filling it again gives
/// the source's table.
#[test]
fn a_generated_block_goes_stale_when_its_source_changes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.rs"),
        "//! Topics:\n//!\n//! | a | b |\n//! |---|---|\n//! | `/x` | [`X`] |\n//!\n//! More.\n",
    )
    .unwrap();
    let page = "Before.\n\n<!-- generated from m.rs: regenerate -->\n| a | b |\n|---|---|\n<!-- end generated -->\n\nAfter.\n";
    let (filled, sources) = fill_generated(page, dir.path());
    assert_eq!(sources, ["m.rs"]);
    assert_ne!(filled, page);
    assert!(
        filled.contains("| `/x` | `X` |\n<!-- end generated -->"),
        "{filled}"
    );
    assert!(filled.starts_with("Before.") && filled.ends_with("After.\n"));
    assert_eq!(fill_generated(&filled, dir.path()).0, filled);
}

/// The code's shape on docs/src/structure.md is what `scripts/structure --summary` counts now,
/// not figures typed once: a change that adds a long function or a large file, or feeds the
/// harness from a new place, shows there. `MJSLAM_WRITE_DOCS=1` rewrites the block.
#[test]
fn the_books_structure_counts_are_the_scripts() {
    const OPEN: &str = "<!-- structure: scripts/structure --summary -->";
    const CLOSE: &str = "<!-- end structure -->";
    let repo = common::repo();
    let out = std::process::Command::new("python3")
        .arg(repo.join("scripts/structure"))
        .arg("--summary")
        .output()
        .expect("python3 runs scripts/structure");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let counts = String::from_utf8(out.stdout).unwrap();
    // What the script counts holds numbers that could fail: the lists' lengths.
    assert!(counts.contains("functions over 80 lines: "), "{counts}");
    assert!(counts.contains("longest function: "), "{counts}");
    let page = repo.join("docs/src/structure.md");
    let text = std::fs::read_to_string(&page).unwrap();
    let open = text.find(OPEN).expect("the page's structure block") + OPEN.len();
    let close = open + text[open..].find(CLOSE).expect("its end");
    let filled = format!(
        "{}\n```text\n{counts}```\n{}",
        &text[..open],
        &text[close..]
    );
    if std::env::var_os("MJSLAM_WRITE_DOCS").is_some() {
        std::fs::write(&page, &filled).unwrap();
    } else {
        assert!(
            filled == text,
            "{}: its structure block is not `scripts/structure --summary`'s output (MJSLAM_WRITE_DOCS=1 cargo test --test suite docs:: rewrites it):\n{counts}",
            page.display()
        );
    }
}
