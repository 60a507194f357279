//! A run's memory stays flat once its map is complete: `mjslam run` of the office laps for 40
//! simulated minutes peaks within 10% of the same run for 20 (the process's own peak RSS, which
//! the summary reports from /proc). With the history kept (`--tum` keeps every sample of the
//! paths) the same measure grows, so it can see growth.

mod common;

/// Peak RSS (MB) of `mjslam run office_long --duration <secs>`, as its summary reports it.
fn peak_mb(secs: u32, extra: &[&str]) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let out = common::mjslam()
        .arg("run")
        .arg(common::repo().join("scenarios/office_long.toml"))
        .args(["--duration", &secs.to_string()])
        .args(extra)
        .arg(dir.path())
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    common::assert_ok(&out);
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("peak memory (RSS)"))
        .unwrap_or_else(|| panic!("no peak memory in the summary:\n{stdout}"));
    line.trim()
        .trim_end_matches("MB")
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("`{line}`: {e}"))
}

#[test]
fn forty_simulated_minutes_peak_within_ten_percent_of_twenty() {
    let (short, long) = (peak_mb(1200, &["--out"]), peak_mb(2400, &["--out"]));
    assert!(
        long <= 1.10 * short,
        "40 min: {long:.1} MB against {short:.1} MB at 20 min ({:.2}×)",
        long / short
    );
    // The control: keeping the history, 20 minutes against 10 grow by far more than that.
    let (short, long) = (peak_mb(600, &["--tum"]), peak_mb(1200, &["--tum"]));
    assert!(
        long > 1.25 * short,
        "with the history: 20 min {long:.1} MB, 10 min {short:.1} MB"
    );
}

/// The patched `mcap` writer (vendor/mcap/PATCHED.md, 5) keeps the summary's chunk indexes as
/// their records, beyond 1 MiB in a temporary file: writing 100 000 chunks grows the process by
/// far less than their indexes (~19 MB as records, ~80 MB as the crate's structs), and a file
/// of 20 000 chunks (its indexes through the file) reads back whole: every chunk indexed, at
/// its place, every message there.
#[test]
fn the_mcap_writers_chunk_indexes_do_not_stay_in_memory() {
    use std::collections::BTreeMap;
    use std::io::Write;
    fn writer<W: Write>(w: W) -> mcap::Writer<mcap::write::NoSeek<W>> {
        mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .disable_seeking(true)
            .create(mcap::write::NoSeek::new(w))
            .unwrap()
    }
    fn one_message_chunks<W: Write>(w: &mut mcap::Writer<mcap::write::NoSeek<W>>, n: u64) {
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let channels: Vec<u16> = (0..14)
            .map(|k| {
                w.add_channel(schema, &format!("/t{k}"), "json", &BTreeMap::new())
                    .unwrap()
            })
            .collect();
        for i in 0..n {
            for (k, &c) in channels.iter().enumerate() {
                let header = mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: i as u32,
                    log_time: i * 1_000_000_000 + k as u64,
                    publish_time: i * 1_000_000_000 + k as u64,
                };
                w.write_to_known_channel(&header, format!("{{\"i\":{i}}}").as_bytes())
                    .unwrap();
            }
            w.flush().unwrap();
        }
        w.finish().unwrap();
    }
    fn rss_kb() -> u64 {
        let status = std::fs::read_to_string("/proc/self/status").unwrap();
        let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    }

    let before = rss_kb();
    let mut w = writer(std::io::sink());
    one_message_chunks(&mut w, 100_000);
    let grown_mb = rss_kb().saturating_sub(before) as f64 / 1024.0;
    drop(w);
    assert!(
        grown_mb < 8.0,
        "100 000 chunks grew the process by {grown_mb:.1} MB"
    );

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many_chunks.mcap");
    let mut w = writer(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ));
    one_message_chunks(&mut w, 20_000);
    drop(w);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(summary.chunk_indexes.len(), 20_000);
    assert_eq!(summary.stats.as_ref().unwrap().chunk_count, 20_000);
    for (i, c) in summary.chunk_indexes.iter().enumerate() {
        let at = c.chunk_start_offset as usize;
        assert_eq!(bytes[at], 0x06, "chunk index {i}: no chunk record at {at}");
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        assert_eq!(9 + len, c.chunk_length, "chunk index {i}: its length");
        assert_eq!(
            c.message_start_time,
            i as u64 * 1_000_000_000,
            "chunk index {i}"
        );
        assert_eq!(c.message_index_offsets.len(), 14, "chunk index {i}");
    }
    // Every message through the index, in order.
    let messages: Vec<_> = summary
        .chunk_indexes
        .iter()
        .flat_map(|c| summary.stream_chunk(&bytes, c).unwrap())
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(messages.len(), 20_000 * 14);
    assert_eq!(&*messages.last().unwrap().data, b"{\"i\":19999}");
}
