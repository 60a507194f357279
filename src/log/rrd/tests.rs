//! The sink's path pieces and batches, against what they must draw.

use super::rerun::LineStrips2D;
use super::*;

type Strip = Vec<(f32, f32)>;
/// A row sent: entity, time (s), strip.
type Row = (String, f64, Strip);
/// A sample: its time (s) and point.
type Sample = (f64, (f32, f32));

/// Drives one path as the sink does (20 Hz samples, a tail row every 0.1 s, a cut every
/// [`CUT_S`] s) and returns every row sent: (entity, time s, strip), and each sample's time.
fn drive(seconds: u64) -> (Vec<Row>, Vec<Sample>) {
    let mut path = PathPieces::new("world/truth/path", TRUTH, order::TRUTH_PATH);
    let mut batch = Batch::default();
    let mut rows = Vec::new();
    let drain = |batch: &mut Batch, rows: &mut Vec<_>| {
        for ((entity, _), r) in std::mem::take(&mut batch.rows) {
            assert!(
                r.lengths.iter().all(|&n| n == 1),
                "{entity}: one strip a row"
            );
            for (t, s) in r.times.into_iter().zip(r.strips) {
                rows.push((entity.clone(), t, s));
            }
        }
    };
    let (mut last_cut, mut last_tail) = (0, None);
    let mut samples = Vec::new();
    for k in 0..seconds * 20 {
        let ns = k * 50_000_000;
        if ns / SECOND_NS >= last_cut + CUT_S {
            last_cut = ns / SECOND_NS;
            path.end_piece_before(&mut batch, ns);
            drain(&mut batch, &mut rows);
        }
        batch.now_s = ns as f64 * 1e-9;
        // Distinct points, exact in f32.
        let p = (k as f32, (k % 7) as f32);
        path.push(&mut batch, ns, p);
        samples.push((batch.now_s, p));
        if last_tail.is_none_or(|t| ns >= t + PATH_SEND_NS) {
            last_tail = Some(ns);
            path.send(&mut batch);
        }
    }
    path.send(&mut batch);
    path.send_piece(&mut batch);
    drain(&mut batch, &mut rows);
    (rows, samples)
}

/// What a viewer draws at `t`: each entity's latest row at or before `t`.
fn drawn(rows: &[Row], t: f64) -> std::collections::HashSet<(u32, u32)> {
    let mut latest: std::collections::BTreeMap<&str, (f64, &Strip)> = Default::default();
    for (e, rt, s) in rows {
        if *rt <= t && latest.get(e.as_str()).is_none_or(|(lt, _)| *rt >= *lt) {
            latest.insert(e, (*rt, s));
        }
    }
    latest
        .values()
        .flat_map(|(_, s)| s.iter().map(|p| (p.0.to_bits(), p.1.to_bits())))
        .collect()
}

#[test]
fn strips_built_straight_into_arrow_are_what_rerun_serializes() {
    let strips = vec![
        vec![(0.0, 1.0), (2.5, -3.0), (f32::MIN_POSITIVE, 1e30)],
        vec![],
        vec![(-0.0, f32::NAN)],
        (0..1000).map(|k| (k as f32 * 0.1, -(k as f32))).collect(),
    ];
    let ours = strips_batch(&strips);
    let theirs = LineStrips2D::update_fields()
        .with_strips(strips.clone())
        .strips
        .unwrap();
    assert_eq!(ours.descriptor, theirs.descriptor);
    assert_eq!(ours.array.data_type(), theirs.array.data_type());
    // Bit for bit (NaN included): the arrays' buffers are equal.
    assert_eq!(ours.array.to_data(), theirs.array.to_data());
    assert_eq!(strips_batch(&[]).array.to_data(), {
        let none: Vec<Vec<(f32, f32)>> = Vec::new();
        LineStrips2D::update_fields()
            .with_strips(none)
            .strips
            .unwrap()
            .array
            .to_data()
    });
}

#[test]
fn a_path_scrubbed_to_any_time_is_drawn_whole_on_a_bounded_set_of_entities() {
    // Two and a half blocks: the slots are reused twice.
    let seconds = 2 * BLOCK_S + BLOCK_S / 2;
    let (rows, samples) = drive(seconds);
    let entities: std::collections::BTreeSet<&str> =
        rows.iter().map(|(e, _, _)| e.as_str()).collect();
    let blocks = entities.iter().filter(|e| e.contains("/block/")).count();
    assert_eq!(blocks, 2, "{entities:?}");
    assert_eq!(entities.len(), SLOTS as usize + 1 + 2, "{entities:?}");
    // Every time around each piece's and block's boundaries, and a grid: everything up to
    // 0.1 s before (the tail's period) is on screen.
    let mut times: Vec<f64> = (0..seconds).map(|q| q as f64 + 0.13).collect();
    for b in (0..seconds).step_by(PIECE_S as usize) {
        for d in [-0.015, -0.005, 0.0, 0.005, 0.015, 0.995, 1.005] {
            times.push(b as f64 + d);
        }
    }
    for t in times {
        let on = drawn(&rows, t);
        let missing = samples
            .iter()
            .filter(|(ts, p)| {
                *ts <= t - 0.1 - 1e-9 && !on.contains(&(p.0.to_bits(), p.1.to_bits()))
            })
            .count();
        assert_eq!(missing, 0, "t = {t}: {missing} samples not drawn");
    }
    // Nothing from the future is drawn.
    for t in [0.5, BLOCK_S as f64 - 0.5, BLOCK_S as f64 + 3.5] {
        let on = drawn(&rows, t);
        let ahead = samples
            .iter()
            .filter(|(ts, p)| *ts > t + 1e-9 && on.contains(&(p.0.to_bits(), p.1.to_bits())))
            .count();
        assert_eq!(ahead, 0, "t = {t}: {ahead} samples from later drawn");
    }
    // A block is its samples in order, from the last of the block before.
    let block1 = &rows
        .iter()
        .find(|(e, _, _)| e.ends_with("/block/00001"))
        .unwrap()
        .2;
    let k0 = (BLOCK_S * 20 - 1) as usize;
    let expect: Vec<(f32, f32)> = samples[k0..k0 + block1.len()].iter().map(|s| s.1).collect();
    assert_eq!(block1.len() as u64, BLOCK_S * 20 + 1);
    assert_eq!(block1, &expect);
    // Each sample is sent at most once in a block row: blocks hold the run's samples once
    // (plus the one each shares with the one before).
    let in_blocks: usize = rows
        .iter()
        .filter(|(e, _, _)| e.contains("/block/"))
        .map(|(_, _, s)| s.len())
        .sum();
    assert_eq!(in_blocks as u64, 2 * BLOCK_S * 20 + 1);
}
