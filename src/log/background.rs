//! A log sink on its own thread: the simulation hands each message over (a copy, through a
//! bounded queue) and the sink's serialization, compression and writing run beside it.
//!
//! Messages go over in batches of [`BATCH`] (a thread hand-over per message would cost more than
//! the writing it saves). The queue holds at most [`QUEUE`] batches; when the writer falls that
//! far behind, the simulation waits for it (back-pressure), so no message is ever dropped. A
//! killed run (SIGKILL) loses what was still queued besides what the sink itself loses. `finish` waits for
//! the writer to write everything queued, finish its file and report; an error the sink met
//! (e.g. a full disk) is returned there, as from the sink itself. A writer that panics is
//! reported at `finish` as an error naming the sink, and the run goes on without it.
//!
//! Order is kept: one queue per sink, read by one thread, in the order the run sent.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Result, anyhow};

use crate::run::{Event, Kind, RunEnd, Sink};

/// Messages handed over at a time (~2 simulated seconds of two_rows). Each hand-over may wake
/// the writer: with batches of 128, two_rows with both logs made 2 021 futex calls and ~800
/// voluntary context switches a run; with 1 024, 1 246 and ~240 (strace, rusage).
pub const BATCH: usize = 1024;

/// Batches the queue holds before the simulation waits for the writer (4096 messages: about
/// 9 simulated seconds of two_rows, whose 100 Hz topics make ~450 messages a second).
pub const QUEUE: usize = 4;

/// What goes over to the writer: an event, or the end.
enum Item {
    Event(Event),
    Finish(Option<Box<RunEnd>>),
}

/// `S` on a thread of its own (see the module's documentation).
pub struct Background<S: Sink + Send + 'static> {
    name: String,
    queue: Option<SyncSender<Vec<Item>>>,
    batch: Vec<Item>,
    worker: Option<JoinHandle<(S, Result<()>)>>,
    /// The sink back from its thread, after `finish` (for its report).
    done: Option<S>,
    /// The sink's [`Sink::wants`], by [`Kind`]: what it does not use is not handed over
    /// (scans then go without their beams' truth).
    wants: [bool; Kind::ALL.len()],
}

impl<S: Sink + Send + 'static> Background<S> {
    /// Moves `sink` to a new thread named after `name` (e.g. the file it writes).
    pub fn spawn(name: &str, sink: S) -> Result<Self> {
        let wants = Kind::ALL.map(|k| sink.wants(k));
        let (tx, rx) = sync_channel(QUEUE);
        let worker = std::thread::Builder::new()
            .name(format!("log {name}"))
            .spawn(move || {
                lower_priority();
                work(sink, rx)
            })
            .map_err(|e| anyhow!("starting the writer thread of {name}: {e}"))?;
        Ok(Self {
            name: name.to_owned(),
            queue: Some(tx),
            batch: Vec::with_capacity(BATCH),
            worker: Some(worker),
            done: None,
            wants,
        })
    }

    fn wanted(&self, kind: Kind) -> bool {
        self.wants[kind as usize]
    }

    fn send(&mut self, item: Item) {
        self.batch.push(item);
        if self.batch.len() >= BATCH {
            self.hand_over();
        }
    }

    fn hand_over(&mut self) {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        // A closed queue means the writer is gone (it panicked): `finish` reports it.
        if let Some(q) = &self.queue
            && q.send(batch).is_err()
        {
            self.queue = None;
        }
    }
}

/// Lowers the calling thread's scheduling priority to nice 10 (Linux applies it per thread,
/// and threads started from it, as rerun's, inherit it): where cores are short the simulation
/// keeps its own, and the writers run in what is left, the bounded queue still holding the
/// simulation back if they fall too far behind. Best effort: a refusal changes nothing else.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority only reads its three integer arguments; gettid has no preconditions.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 10);
    }
}

fn work<S: Sink>(mut sink: S, rx: Receiver<Vec<Item>>) -> (S, Result<()>) {
    for item in rx.iter().flatten() {
        match item {
            Item::Event(e) => sink.event(&e),
            Item::Finish(end) => {
                let result = sink.finish(end.as_deref());
                return (sink, result);
            }
        }
    }
    // The run side went away without finishing (it is being dropped): finish as interrupted
    // by an error, so the file is still complete and readable.
    let result = sink.finish(None);
    (sink, result)
}

impl<S: Sink + Send + 'static> Sink for Background<S> {
    fn event(&mut self, event: &Event) {
        if let Some(copy) = event.copy_for(|k| self.wanted(k)) {
            self.send(Item::Event(copy));
        }
    }
    fn wants(&self, kind: Kind) -> bool {
        self.wanted(kind)
    }
    /// Hands the end over (once); the writer finishes its file while the run goes on.
    fn begin_finish(&mut self, end: Option<&RunEnd>) {
        if self.queue.is_none() {
            return;
        }
        self.send(Item::Finish(end.map(|e| Box::new(e.clone()))));
        self.hand_over();
        self.queue = None;
    }
    fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
        self.begin_finish(end);
        let Some(worker) = self.worker.take() else {
            return Ok(());
        };
        match worker.join() {
            Ok((sink, result)) => {
                self.done = Some(sink);
                result
            }
            Err(panic) => {
                let why = panic
                    .downcast_ref::<String>()
                    .map(String::as_str)
                    .or_else(|| panic.downcast_ref::<&str>().copied())
                    .unwrap_or("no message");
                Err(anyhow!("the log writer of {} stopped: {why}", self.name))
            }
        }
    }
    fn report(&self) -> Option<String> {
        self.done.as_ref().and_then(Sink::report)
    }
}

impl<S: Sink + Send + 'static> Drop for Background<S> {
    fn drop(&mut self) {
        // Not finished (an early return on an error): let the writer write what it was given
        // and finish its file.
        self.hand_over();
        self.queue = None;
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use crate::msg::{LaserScan, WheelTicks};
    use crate::truth::BeamTruth;

    /// Records what it gets, and fails its finish when told to.
    #[derive(Default)]
    struct Probe {
        poses: Vec<(u64, Pose2)>,
        finished: Option<Option<f64>>,
        fail: bool,
        /// What it says it does not want, and what it got: the method, and for a scan the
        /// length of its beams' truth.
        unwanted: Vec<Kind>,
        got: Vec<(&'static str, usize)>,
    }

    impl Sink for Probe {
        fn event(&mut self, event: &Event) {
            match event {
                Event::TruePose { stamp_ns, pose } => {
                    self.poses.push((*stamp_ns, *pose));
                    self.got.push(("true_pose", 0));
                }
                Event::WheelTicks(_) => self.got.push(("wheel_ticks", 0)),
                Event::SlamPose { .. } => self.got.push(("slam_pose", 0)),
                Event::Scan(s) => self.got.push(("scan", s.truth.len())),
                Event::ObservationTruth(_) => self.got.push(("observation_truth", 0)),
                _ => {}
            }
        }
        fn wants(&self, kind: Kind) -> bool {
            !self.unwanted.contains(&kind)
        }
        fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
            self.finished = Some(end.map(|e| e.sim_time));
            if self.fail {
                Err(anyhow!("disk full"))
            } else {
                Ok(())
            }
        }
        fn report(&self) -> Option<String> {
            Some(format!("{} poses", self.poses.len()))
        }
    }

    #[test]
    fn every_message_arrives_in_order_past_a_full_queue_and_finish_waits_for_them() {
        let mut b = Background::spawn("probe", Probe::default()).unwrap();
        let n = 3 * (QUEUE * BATCH) as u64 + 7;
        for k in 0..n {
            b.event(&Event::TruePose {
                stamp_ns: k,
                pose: Pose2::new(k as f64, 0.0, 0.0),
            });
        }
        let end = RunEnd {
            distance: 0.0,
            sim_time: 12.5,
            steps: 0,
            waypoints_reached: 0,
            route_done: false,
            final_truth: Pose2::default(),
            final_odometry: Pose2::default(),
            max_tilt: 0.0,
            warnings: Vec::new(),
            interrupted: false,
        };
        b.finish(Some(&end)).unwrap();
        let p = b.done.as_ref().unwrap();
        assert_eq!(p.poses.len() as u64, n);
        assert!(
            p.poses
                .iter()
                .enumerate()
                .all(|(k, (ns, q))| *ns == k as u64 && q.x == k as f64)
        );
        assert_eq!(p.finished, Some(Some(12.5)));
        assert_eq!(b.report().as_deref(), Some(&*format!("{n} poses")));
    }

    #[test]
    fn a_message_goes_over_only_to_a_sink_that_wants_it() {
        let scan = LaserScan::instant(7, -1.0, 0.01, 0.1, 8.0, vec![2.0; 360]);
        let truth = vec![
            BeamTruth {
                distance: 2.0,
                geom: Some(3),
            };
            360
        ];
        let all = [
            ("true_pose", 0),
            ("wheel_ticks", 0),
            ("slam_pose", 0),
            ("scan", 360),
            ("observation_truth", 0),
        ];
        type Got<'a> = &'a [(&'a str, usize)];
        let cases: [(&[Kind], Got); 6] = [
            (&[], &all),
            (&[Kind::Truth], &all[1..]),
            (
                &[Kind::WheelTicks, Kind::SlamPose],
                &[all[0], all[3], all[4]],
            ),
            (&[Kind::Scan], &[all[0], all[1], all[2], all[4]]),
            (
                &[Kind::BeamTruth],
                &[all[0], all[1], all[2], ("scan", 0), all[4]],
            ),
            (&[Kind::ObservationTruth], &all[..4]),
        ];
        for (unwanted, expected) in cases {
            let probe = Probe {
                unwanted: unwanted.to_vec(),
                ..Probe::default()
            };
            let mut b = Background::spawn("probe", probe).unwrap();
            for m in Kind::ALL {
                assert_eq!(b.wants(m), !unwanted.contains(&m), "{m:?}");
            }
            for e in [
                Event::TruePose {
                    stamp_ns: 1,
                    pose: Pose2::default(),
                },
                Event::WheelTicks(WheelTicks {
                    stamp_ns: 1,
                    left: 2,
                    right: 3,
                }),
                Event::SlamPose {
                    stamp_ns: 1,
                    pose: Pose2::default(),
                    covariance: [[0.0; 3]; 3],
                },
                Event::Scan(Box::new(crate::run::Scan {
                    scan: scan.clone(),
                    truth: truth.clone(),
                })),
                Event::ObservationTruth(Box::default()),
            ] {
                b.event(&e);
            }
            b.finish(None).unwrap();
            assert_eq!(
                b.done.as_ref().unwrap().got,
                expected,
                "without {unwanted:?}"
            );
        }
    }

    /// Finishes only once every sink of its group has begun finishing (or after 10 s), and
    /// says whether they all had.
    struct Rendezvous {
        entered: std::sync::Arc<std::sync::atomic::AtomicUsize>,
        group: usize,
        all_met: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    }

    impl Sink for Rendezvous {
        fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
            use std::sync::atomic::Ordering::SeqCst;
            self.entered.fetch_add(1, SeqCst);
            let t = std::time::Instant::now();
            while self.entered.load(SeqCst) < self.group
                && t.elapsed() < std::time::Duration::from_secs(10)
            {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            if self.entered.load(SeqCst) >= self.group {
                self.all_met.fetch_add(1, SeqCst);
            }
            Ok(())
        }
    }

    #[test]
    fn a_tee_lets_its_writers_finish_side_by_side() {
        // Each writer's finish waits for the other's to begin: a Tee that waited for one
        // writer before handing the end to the next would leave the first waiting alone.
        let entered = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let all_met = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let sink = || Rendezvous {
            entered: entered.clone(),
            group: 2,
            all_met: all_met.clone(),
        };
        let mut tee = crate::run::Tee {
            sinks: vec![
                Box::new(Background::spawn("a", sink()).unwrap()),
                Box::new(Background::spawn("b", sink()).unwrap()),
            ],
        };
        tee.finish(None).unwrap();
        assert_eq!(all_met.load(std::sync::atomic::Ordering::SeqCst), 2);
    }

    #[test]
    fn the_sinks_error_comes_back_from_finish() {
        let probe = Probe {
            fail: true,
            ..Probe::default()
        };
        let mut b = Background::spawn("probe", probe).unwrap();
        b.event(&Event::TruePose {
            stamp_ns: 1,
            pose: Pose2::default(),
        });
        let e = b.finish(None).unwrap_err();
        assert_eq!(e.to_string(), "disk full");
    }
}
