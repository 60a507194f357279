//! Paths drawn in pieces on a bounded set of entities, and the rows batched into chunks.

use super::rerun::{
    LineStrips2D, Points2D, Radius, RecordingStream, RecordingStreamResult, Scalars,
};

use crate::geometry::Pose2;

use super::rerun;
use super::*;

/// One path, sent in pieces of [`PIECE_S`] simulated seconds on [`SLOTS`] entities taken in
/// turn (`…/path/NN`), and in blocks of [`BLOCK_S`] seconds (`…/path/block/NNNNN`, N counting
/// blocks), so that what is drawn once stays on screen, the file grows linearly with the run
/// and the number of entities grows by three (the three paths) every [`BLOCK_S`] seconds.
/// Within a piece its slot gets a row at every whole second (the piece so far), and the path's
/// `…/path/tail` entity one every 0.1 s (the points since that second). When a block is
/// complete, its samples go in one row on its block entity (each sample is sent once more, not
/// the path again); the slots then take the next block's pieces, a slot drawing its last
/// block's piece (under that block's strip, the same points) until its new piece begins. At
/// any time the blocks, slots and tail draw the whole path up to then.
///
/// It was one entity per piece (every 5 s): 720 more every 20 minutes, and rerun's file sink
/// keeps a schema column per entity and component for the footer until the file is finished,
/// ~28 KB an entity: an office run with --rrd took 54.8 MB at 20 minutes and 75.3 at 40.
pub(super) struct PathPieces {
    pub(super) entity: &'static str,
    pub(super) tail: String,
    /// The slots' entity names.
    pub(super) slots: Vec<String>,
    /// Carried in every row (a static style of its own would be a chunk of its own).
    pub(super) style: PathStyle,
    pub(super) piece: u64,
    pub(super) second: u64,
    pub(super) points: Vec<(f32, f32)>,
    /// Where the tail starts in `points`: at the sample before the last whole second.
    pub(super) tail_from: usize,
    /// Samples not yet in a tail row, and not yet in a row of the piece.
    pub(super) tail_unsent: bool,
    pub(super) piece_unsent: bool,
    /// The block the samples are in, and its samples so far (from the last sample of the
    /// block before).
    pub(super) block: u64,
    pub(super) block_points: Vec<(f32, f32)>,
}

impl PathPieces {
    pub(super) fn new(entity: &'static str, color: u32, order: f32) -> Self {
        Self {
            entity,
            tail: format!("{entity}/tail"),
            slots: (0..SLOTS).map(|i| format!("{entity}/{i:02}")).collect(),
            style: PathStyle {
                color,
                radius: 1.25,
                order,
            },
            piece: 0,
            second: 0,
            points: Vec::new(),
            tail_from: 0,
            tail_unsent: false,
            piece_unsent: false,
            block: 0,
            block_points: Vec::new(),
        }
    }

    /// Adds a pose sample at `stamp_ns`. A new second sends the piece so far and restarts the
    /// tail; a new piece (every [`PIECE_S`] s) begins where the last one ended, a new block
    /// (every [`BLOCK_S`] s) sends the one before.
    pub(super) fn push(&mut self, batch: &mut Batch, stamp_ns: u64, p: (f32, f32)) {
        let second = stamp_ns / SECOND_NS;
        if second != self.second {
            self.send_piece(batch);
            let piece = second / PIECE_S;
            if piece != self.piece {
                self.end_block_before(batch, piece);
                self.points = self.points.last().copied().into_iter().collect();
                self.piece = piece;
            }
            self.tail_from = self.points.len().saturating_sub(1);
            self.second = second;
        }
        self.points.push(p);
        self.block_points.push(p);
        self.tail_unsent = true;
        self.piece_unsent = true;
    }

    /// The points since the last whole second, as a row of the tail.
    pub(super) fn send(&mut self, batch: &mut Batch) {
        if !self.tail_unsent {
            return;
        }
        self.tail_unsent = false;
        let strip = self.points[self.tail_from..].to_vec();
        batch.path(&self.tail, strip, self.style);
    }

    /// The piece so far, as a row of its slot.
    pub(super) fn send_piece(&mut self, batch: &mut Batch) {
        if !self.piece_unsent {
            return;
        }
        self.piece_unsent = false;
        let slot = &self.slots[(self.piece % SLOTS) as usize];
        batch.path(slot, self.points.clone(), self.style);
    }

    /// Sends the block's samples as a row of its own entity if `piece` is in a later block,
    /// and begins the next block at the last sample.
    pub(super) fn end_block_before(&mut self, batch: &mut Batch, piece: u64) {
        let block = piece / SLOTS;
        if block == self.block {
            return;
        }
        let last = self.block_points.last().copied();
        let strip = std::mem::replace(&mut self.block_points, last.into_iter().collect());
        if !strip.is_empty() {
            let entity = format!("{}/block/{:05}", self.entity, self.block);
            batch.path(&entity, strip, self.style);
        }
        self.block = block;
    }

    /// Sends the piece so far (and the block, if complete) if the sample at `stamp_ns` would
    /// begin a new piece: at a cut, a piece's last row then goes with the piece's other rows
    /// instead of a chunk of its own, and a block's row before the cut.
    pub(super) fn end_piece_before(&mut self, batch: &mut Batch, stamp_ns: u64) {
        let piece = (stamp_ns / SECOND_NS) / PIECE_S;
        if piece != self.piece {
            self.send_piece(batch);
            self.end_block_before(batch, piece);
        }
    }
}

/// A path row's colour, width (ui points) and draw order.
#[derive(Clone, Copy)]
pub(super) struct PathStyle {
    pub(super) color: u32,
    pub(super) radius: f32,
    pub(super) order: f32,
}

/// What a row holds, by archetype.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Kind {
    Points,
    Strips,
    Scalar,
    Pose,
}

/// One entity's rows since the last cut.
#[derive(Default)]
pub(super) struct Rows {
    pub(super) times: Vec<f64>,
    pub(super) scans: Vec<i64>,
    /// Instances per row (points, strips; 1 for scalars and poses).
    pub(super) lengths: Vec<usize>,
    pub(super) points: Vec<(f32, f32)>,
    pub(super) strips: Vec<Vec<(f32, f32)>>,
    pub(super) values: Vec<f64>,
    pub(super) poses: Vec<Pose2>,
    /// Each row's style, for rows of one strip that carry it (paths).
    pub(super) styles: Vec<PathStyle>,
}

/// The rows since the last cut, every entity's sent as one chunk at the next
/// (`send_columns`): one call per entity and cut instead of one per entity and step. Each
/// entity's style (colour, radius, draw order) is static, logged once.
#[derive(Default)]
pub(super) struct Batch {
    pub(super) now_s: f64,
    pub(super) scan: i64,
    pub(super) rows: std::collections::BTreeMap<(String, Kind), Rows>,
    pub(super) styled: std::collections::BTreeSet<String>,
    /// Static logs waiting to be written (they go first, at the next send).
    pub(super) statics: Vec<(String, Vec<rerun::SerializedComponentBatch>)>,
}

impl Batch {
    pub(super) fn row(&mut self, entity: &str, kind: Kind, len: usize) -> &mut Rows {
        let rows = self.rows.entry((entity.to_owned(), kind)).or_default();
        rows.times.push(self.now_s);
        rows.scans.push(self.scan);
        rows.lengths.push(len);
        rows
    }

    pub(super) fn points(&mut self, entity: &str, points: Vec<(f32, f32)>) {
        self.row(entity, Kind::Points, points.len())
            .points
            .extend(points);
    }

    pub(super) fn strips(&mut self, entity: &str, strips: Vec<Vec<(f32, f32)>>) {
        self.row(entity, Kind::Strips, strips.len())
            .strips
            .extend(strips);
    }

    /// A path's row: one strip, with its style.
    pub(super) fn path(&mut self, entity: &str, strip: Vec<(f32, f32)>, style: PathStyle) {
        let rows = self.row(entity, Kind::Strips, 1);
        rows.strips.push(strip);
        rows.styles.push(style);
    }

    /// A row of one value per series of `entity`.
    pub(super) fn scalars(&mut self, entity: &str, values: &[f64]) {
        self.row(entity, Kind::Scalar, values.len())
            .values
            .extend_from_slice(values);
    }

    pub(super) fn pose(&mut self, entity: &str, p: Pose2) {
        self.row(entity, Kind::Pose, 1).poses.push(p);
    }

    /// Logs what `style` builds as `entity`'s static components, the first time only (rerun's
    /// archetype builders serialize as they go: building a style at every step and dropping
    /// it cost the writer ~20 M instructions a two_rows run).
    pub(super) fn style<A: rerun::AsComponents>(
        &mut self,
        entity: &str,
        style: impl FnOnce() -> A,
    ) {
        if !self.styled.contains(entity) {
            self.styled.insert(entity.to_owned());
            self.statics
                .push((entity.to_owned(), style().as_serialized_batches()));
        }
    }

    /// Sends everything batched: the static styles, then each entity's rows as one chunk.
    pub(super) fn send(&mut self, rec: &RecordingStream) -> RecordingStreamResult<()> {
        for (entity, batches) in std::mem::take(&mut self.statics) {
            rec.log_serialized_batches(entity, true, batches)?;
        }
        // An entity's rows of several kinds at the same times (the scan: its transform and its
        // points) go as one chunk.
        let mut pending: Option<Chunk> = None;
        for ((entity, kind), mut r) in std::mem::take(&mut self.rows) {
            let (times, scans) = (std::mem::take(&mut r.times), std::mem::take(&mut r.scans));
            let columns = Self::columns(kind, r)?;
            match &mut pending {
                Some(c) if c.entity == entity && c.times == times && c.scans == scans => {
                    c.columns.extend(columns)
                }
                _ => {
                    let next = Chunk {
                        entity,
                        times,
                        scans,
                        columns,
                    };
                    if let Some(done) = pending.replace(next) {
                        done.send(rec)?;
                    }
                }
            }
        }
        if let Some(done) = pending {
            done.send(rec)?;
        }
        Ok(())
    }

    /// One entity's rows of one kind as columns.
    pub(super) fn columns(
        kind: Kind,
        r: Rows,
    ) -> RecordingStreamResult<Vec<rerun::SerializedComponentColumn>> {
        Ok(match kind {
            Kind::Points => Points2D::update_fields()
                .with_positions(r.points)
                .columns(r.lengths)?
                .collect(),
            Kind::Strips if !r.styles.is_empty() => {
                // Path rows: one strip and one style each.
                debug_assert!(r.lengths.iter().all(|&n| n == 1));
                let mut a = LineStrips2D::update_fields()
                    .with_colors(r.styles.iter().map(|s| s.color))
                    .with_radii(r.styles.iter().map(|s| Radius::new_ui_points(s.radius)))
                    .with_many_draw_order(r.styles.iter().map(|s| s.order));
                a.strips = Some(strips_batch(&r.strips));
                a.columns(r.lengths)?.collect()
            }
            Kind::Strips => {
                let mut a = LineStrips2D::update_fields();
                a.strips = Some(strips_batch(&r.strips));
                a.columns(r.lengths)?.collect()
            }
            Kind::Scalar => Scalars::update_fields()
                .with_scalars(r.values)
                .columns(r.lengths)?
                .collect(),
            Kind::Pose => rerun::Transform3D::update_fields()
                .with_many_translation(r.poses.iter().map(|p| [p.x as f32, p.y as f32, 0.0]))
                .with_many_rotation_axis_angle(r.poses.iter().map(|p| {
                    rerun::RotationAxisAngle::new(
                        [0.0, 0.0, 1.0],
                        rerun::Angle::from_radians(p.theta as f32),
                    )
                }))
                .columns_of_unit_batches()?
                .collect(),
        })
    }
}

/// `strips` as the `LineStrips2D:strips` component, built straight into arrow: what rerun's
/// own serialization of them makes (`LineStrip2D::to_arrow`, a `Vec` a strip and an `Option` a
/// point on the way), for a fifth of the instructions (3.7 M instead of 17.8 M a two_rows run,
/// most of them the paths' rows).
pub(super) fn strips_batch(strips: &[Vec<(f32, f32)>]) -> rerun::SerializedComponentBatch {
    use rerun::external::arrow::array::{Array as _, FixedSizeListArray, Float32Array, ListArray};
    use rerun::external::arrow::buffer::OffsetBuffer;
    use rerun::external::arrow::datatypes::{DataType, Field};
    use std::sync::Arc;
    let mut values = vec![0.0f32; 2 * strips.iter().map(Vec::len).sum::<usize>()];
    let mut rest = values.as_mut_slice();
    for strip in strips {
        let (head, tail) = rest.split_at_mut(2 * strip.len());
        for (v, &(x, y)) in head.chunks_exact_mut(2).zip(strip) {
            v[0] = x;
            v[1] = y;
        }
        rest = tail;
    }
    let points = FixedSizeListArray::new(
        Arc::new(Field::new("item", DataType::Float32, false)),
        2,
        Arc::new(Float32Array::from(values)),
        None,
    );
    let list = ListArray::new(
        Arc::new(Field::new("item", points.data_type().clone(), false)),
        OffsetBuffer::<i32>::from_lengths(strips.iter().map(Vec::len)),
        Arc::new(points),
        None,
    );
    rerun::SerializedComponentBatch::new(Arc::new(list), LineStrips2D::descriptor_strips())
}

/// One entity's rows since the last cut, as columns: one chunk.
pub(super) struct Chunk {
    pub(super) entity: String,
    pub(super) times: Vec<f64>,
    pub(super) scans: Vec<i64>,
    pub(super) columns: Vec<rerun::SerializedComponentColumn>,
}

impl Chunk {
    pub(super) fn send(self, rec: &RecordingStream) -> RecordingStreamResult<()> {
        let index = [
            rerun::log::TimeColumn::new_duration_secs(TIMELINE, self.times),
            rerun::log::TimeColumn::new_sequence(SCAN_TIMELINE, self.scans),
        ];
        rec.send_columns(self.entity, index, self.columns)
    }
}
