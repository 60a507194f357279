//! Which logs a run writes (the sinks from the command line's flags) and when the map is
//! logged.

use super::{background, mcap, ros2, rrd};

/// The logs a command writes: an MCAP (Foxglove's schemas, or a ROS 2 bag), a rerun
/// recording, a stream to a rerun viewer.
#[derive(Debug, Clone, Default)]
pub struct Logs {
    /// The MCAP file.
    pub mcap: Option<std::path::PathBuf>,
    /// The MCAP as a ROS 2 bag ([`ros2`]) instead of Foxglove's profile ([`mcap`]).
    pub ros2: bool,
    /// The rerun recording (.rrd).
    pub rrd: Option<std::path::PathBuf>,
    /// The .rrd without rerun's footer ([`rrd::RrdSink::without_footer`]).
    pub rrd_no_footer: bool,
    /// A running rerun viewer to stream to (its gRPC URL).
    pub connect: Option<String>,
    /// Start the rerun viewer found on PATH and stream to it.
    pub spawn: bool,
}

impl Logs {
    /// The sinks asked for, each on a thread of its own beside the simulation
    /// ([`background`]); files are created now, so a bad path fails before the run. `role`
    /// names the recording in rerun ("run", "replay").
    pub fn sinks(&self, role: &'static str) -> anyhow::Result<crate::run::Tee> {
        use background::Background;
        let mut tee = crate::run::Tee::default();
        if let Some(p) = &self.mcap {
            let name = p.display().to_string();
            let sink: Box<dyn crate::run::Sink> = if self.ros2 {
                Box::new(Background::spawn(&name, ros2::Ros2Sink::create(p)?)?)
            } else {
                Box::new(Background::spawn(&name, mcap::McapSink::create(p)?)?)
            };
            tee.sinks.push(sink);
        }
        let mut rrd = |target: rrd::Target, name: String| -> anyhow::Result<()> {
            let mut sink = rrd::RrdSink::new(target.clone(), role)?;
            if self.rrd_no_footer && matches!(target, rrd::Target::File(_)) {
                sink = sink.without_footer();
            }
            tee.sinks.push(Box::new(Background::spawn(&name, sink)?));
            Ok(())
        };
        if let Some(p) = &self.rrd {
            rrd(rrd::Target::File(p.clone()), p.display().to_string())?;
        }
        if let Some(url) = &self.connect {
            rrd(rrd::Target::Connect(url.clone()), url.clone())?;
        }
        if self.spawn {
            rrd(rrd::Target::Spawn, "the spawned viewer".into())?;
        }
        Ok(tee)
    }
}

/// When a log writes the whole map again: every 0.5 s of simulated time while the map has up
/// to 100 features, and every `0.5 s × n / 100` beyond, so that the map's share of a log stays
/// about constant in bytes per simulated second as the map grows (1000 features: every 5 s).
/// The pose and its covariance are written at every step regardless.
#[derive(Debug, Clone, Default)]
pub struct MapSchedule {
    last_ns: Option<u64>,
}

impl MapSchedule {
    /// The period for a map of `n` features, ns.
    pub fn period_ns(n: usize) -> u64 {
        500_000_000 * (n as u64).div_ceil(100).max(1)
    }

    /// Whether the map of `n` features is due at `ns` (and, if so, marks it written).
    pub fn due(&mut self, ns: u64, n: usize) -> bool {
        let due = self
            .last_ns
            .is_none_or(|t| ns >= t.saturating_add(Self::period_ns(n)));
        if due {
            self.last_ns = Some(ns);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::MapSchedule;

    #[test]
    fn the_map_is_due_every_half_second_up_to_100_features_and_less_often_beyond() {
        let due_times = |n: usize| {
            let mut m = MapSchedule::default();
            (0..=100u64)
                .map(|k| k * 100_000_000)
                .filter(|&ns| m.due(ns, n))
                .count()
        };
        // 10 s at 10 Hz: 21 maps (t = 0, 0.5, …, 10 s) up to 100 features, 5 at 450 (every
        // 2.5 s), 3 at 1000 (every 5 s).
        assert_eq!(due_times(0), 21);
        assert_eq!(due_times(100), 21);
        assert_eq!(due_times(450), 5);
        assert_eq!(due_times(1000), 3);
    }
}
