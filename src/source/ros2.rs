//! Reading a ROS 2 bag (an MCAP of profile `ros2`, from any robot) for `mjslam replay BAG
//! --scan-topic /scan --odom-topic /odom [--imu-topic /imu]`: its `sensor_msgs/msg/LaserScan`,
//! `nav_msgs/msg/Odometry` (and `sensor_msgs/msg/Imu`) messages in stamp order, and the
//! laser's mount from `/tf_static` when the bag has it.

use std::path::Path;

use super::{Error, Place, Problem};
use crate::geometry::Pose2;
use crate::log::ros2::msgs::{self, TfMessage, from_cdr};
use crate::msg::{LaserScan, OdometryPose};
use crate::run::Event;

/// What `replay` needs of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct Bag {
    /// IMU readings ([`Event::Imu`]), odometry poses ([`Event::OdometryPose`]) and raw scans
    /// ([`Event::Scan`]) by stamp (in that order at equal stamps).
    pub events: Vec<Event>,
    /// The scans' frame (their `header.frame_id`).
    pub scan_frame: String,
    /// `base_link → <scan frame>` from `/tf_static`, when the bag has it (the odometry's
    /// `child_frame_id` as the base).
    pub laser_mount: Option<Pose2>,
    /// `/mjslam/run_start`'s JSON when the bag is one of ours.
    pub run_start: Option<String>,
}

/// The profile of an MCAP file's header, if it is an MCAP file: from the file's first MiB
/// (the header record comes first; a larger one is no header of a readable file).
pub fn profile(path: &Path) -> Option<String> {
    profile_of(&mut std::fs::File::open(path).ok()?)
}

/// [`profile`] of an open file, read from where it stands (the caller rewinds it to read on).
pub fn profile_of(file: &mut impl std::io::Read) -> Option<String> {
    use std::io::Read;
    let mut bytes = Vec::new();
    file.take(1 << 20).read_to_end(&mut bytes).ok()?;
    let mut reader = mcap::read::LinearReader::new(&bytes).ok()?;
    match reader.next()?.ok()? {
        mcap::records::Record::Header(h) => Some(h.profile),
        _ => None,
    }
}

const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
const ODOMETRY: &str = "nav_msgs/msg/Odometry";
const IMU: &str = "sensor_msgs/msg/Imu";

/// Reads `scan_topic` and `odom_topic` of the bag at `path`.
pub fn read(path: &Path, scan_topic: &str, odom_topic: &str) -> Result<Bag, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::file(path, e))?;
    read_from(file, path, scan_topic, odom_topic, None)
}

/// [`read`] from the bag already open as `file` (from its start; `path` names it in errors),
/// with `imu_topic`'s readings too when given.
pub fn read_from(
    mut file: std::fs::File,
    path: &Path,
    scan_topic: &str,
    odom_topic: &str,
    imu_topic: Option<&str>,
) -> Result<Bag, Error> {
    use std::io::Read;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes)
        .map_err(|e| Error::file(path, e))?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| Error::file(path, e))?;
    let mut reader = Reader {
        path,
        scan_topic,
        odom_topic,
        imu_topic,
        topics: Default::default(),
        odoms: Vec::new(),
        scans: Vec::new(),
        imus: Vec::new(),
        scan_frame: None,
        base_frame: None,
        statics: Vec::new(),
        run_start: None,
    };
    for (k, m) in stream.enumerate() {
        let m = m.map_err(|e| Error::new(path, Place::Part(format!("message {k}")), e))?;
        reader.message(k, &m)?;
    }
    reader.finish()
}

/// A bag being read: what its messages gave so far.
struct Reader<'a> {
    path: &'a Path,
    scan_topic: &'a str,
    odom_topic: &'a str,
    imu_topic: Option<&'a str>,
    /// Every topic met, with its schema.
    topics: std::collections::BTreeMap<String, String>,
    /// The odometry poses with their header stamps.
    odoms: Vec<(u64, OdometryPose)>,
    scans: Vec<LaserScan>,
    imus: Vec<crate::msg::Imu>,
    scan_frame: Option<String>,
    /// The odometry's `child_frame_id`.
    base_frame: Option<String>,
    statics: Vec<msgs::TransformStamped>,
    run_start: Option<String>,
}

impl Reader<'_> {
    /// The `k`-th message of the bag.
    fn message(&mut self, k: usize, m: &mcap::Message<'_>) -> Result<(), Error> {
        let topic = m.channel.topic.as_str();
        let path = self.path;
        let place = || Place::Message {
            topic: topic.to_owned(),
            index: Some(k),
            log_time_ns: m.log_time,
        };
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        self.topics
            .entry(topic.to_owned())
            .or_insert_with(|| schema.to_owned());
        let is_imu = self.imu_topic == Some(topic);
        if topic == self.scan_topic || topic == self.odom_topic || is_imu {
            self.check_channel(topic, schema, &m.channel.message_encoding, is_imu)?;
        }
        let at = |problem: Problem| Error::new(path, place(), problem);
        let bad = |e: cdr::Error| {
            at(Problem::Decode {
                schema: schema.to_owned(),
                reason: e.to_string(),
            })
        };
        if topic == self.odom_topic {
            let o: msgs::Odometry = from_cdr(&m.data).map_err(bad)?;
            self.base_frame
                .get_or_insert_with(|| o.child_frame_id.clone());
            self.odoms.push(odometry(&o).map_err(at)?);
        } else if topic == self.scan_topic {
            let s: msgs::LaserScan = from_cdr(&m.data).map_err(bad)?;
            self.scan_frame
                .get_or_insert_with(|| s.header.frame_id.clone());
            self.scans.push(scan(&s).map_err(at)?);
        } else if is_imu {
            let i: msgs::Imu = from_cdr(&m.data).map_err(bad)?;
            self.imus.push(imu(&i).map_err(at)?);
        } else if topic == "/tf_static" && schema == "tf2_msgs/msg/TFMessage" {
            if let Ok(tf) = from_cdr::<TfMessage>(&m.data) {
                self.statics.extend(tf.transforms);
            }
        } else if topic == crate::log::ros2::RUN_START
            && let Ok(r) = from_cdr::<msgs::Record>(&m.data)
        {
            self.run_start = Some(r.json);
        }
        Ok(())
    }

    /// A topic the replay reads must hold the type it reads, in CDR.
    fn check_channel(
        &self,
        topic: &str,
        schema: &str,
        encoding: &str,
        is_imu: bool,
    ) -> Result<(), Error> {
        let expected = if topic == self.scan_topic {
            LASER_SCAN
        } else if is_imu {
            IMU
        } else {
            ODOMETRY
        };
        if schema != expected {
            return Err(Error::file(
                self.path,
                format!("{topic} is of type `{schema}`, expected `{expected}`"),
            ));
        }
        if encoding != "cdr" {
            return Err(Error::file(
                self.path,
                format!("{topic} is encoded as `{encoding}`, expected `cdr` (a ROS 2 bag)"),
            ));
        }
        Ok(())
    }

    /// The bag read: every topic asked for has messages, each in stamp order; the events by
    /// stamp and the laser's mount.
    fn finish(self) -> Result<Bag, Error> {
        self.check_counts()?;
        self.check_order()?;
        let scan_frame = self.scan_frame.unwrap_or_default();
        let base = self.base_frame.unwrap_or_else(|| "base_link".into());
        let laser_mount = self
            .statics
            .iter()
            .find(|t| t.header.frame_id == base && t.child_frame_id == scan_frame)
            .map(|t| {
                let tr = &t.transform;
                Pose2::new(tr.translation.x, tr.translation.y, tr.rotation.to_yaw())
            });
        let mut events: Vec<(u64, u8, Event)> = self
            .odoms
            .into_iter()
            .map(|(ns, mut o)| {
                o.stamp_ns = ns;
                (ns, 1, Event::OdometryPose(o))
            })
            .chain(self.scans.into_iter().map(|scan| {
                let stamp_ns = scan.stamp_ns;
                let scan = crate::run::Scan {
                    scan,
                    truth: Vec::new(),
                };
                (stamp_ns, 2, Event::Scan(Box::new(scan)))
            }))
            .chain(
                self.imus
                    .into_iter()
                    .map(|i| (i.stamp_ns, 0, Event::Imu(i))),
            )
            .collect();
        events.sort_by_key(|e| (e.0, e.1));
        Ok(Bag {
            events: events.into_iter().map(|e| e.2).collect(),
            scan_frame,
            laser_mount,
            run_start: self.run_start,
        })
    }

    /// Every topic asked for has messages; an error lists the bag's topics otherwise.
    fn check_counts(&self) -> Result<(), Error> {
        let mut counts = vec![
            (self.scan_topic, self.scans.len()),
            (self.odom_topic, self.odoms.len()),
        ];
        if let Some(t) = self.imu_topic {
            counts.push((t, self.imus.len()));
        }
        let Some((topic, _)) = counts.into_iter().find(|&(_, n)| n == 0) else {
            return Ok(());
        };
        let listing = if self.topics.is_empty() {
            "no messages".to_owned()
        } else {
            self.topics
                .iter()
                .map(|(t, s)| format!("{t} ({s})"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        Err(Error::file(
            self.path,
            format!("no messages on {topic}; the bag has: {listing}"),
        ))
    }

    /// Each topic's stamps do not go back.
    fn check_order(&self) -> Result<(), Error> {
        for (topic, stamps) in [
            (
                self.odom_topic,
                self.odoms.iter().map(|o| o.0).collect::<Vec<_>>(),
            ),
            (
                self.scan_topic,
                self.scans.iter().map(|s| s.stamp_ns).collect(),
            ),
            (
                self.imu_topic.unwrap_or_default(),
                self.imus.iter().map(|i| i.stamp_ns).collect(),
            ),
        ] {
            if let Some(i) = stamps.windows(2).position(|w| w[1] < w[0]) {
                return Err(Error::new(
                    self.path,
                    Place::Part(topic.to_owned()),
                    format!(
                        "message {} is stamped {:.9} s, before the one before it ({:.9} s): \
                         expected stamps that do not go back",
                        i + 1,
                        stamps[i + 1] as f64 * 1e-9,
                        stamps[i] as f64 * 1e-9
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A `nav_msgs/msg/Odometry` as its header stamp and the pose with its twist's covariance.
fn odometry(o: &msgs::Odometry) -> Result<(u64, OdometryPose), Problem> {
    let p = &o.pose.pose;
    let pose = Pose2::new(p.position.x, p.position.y, p.orientation.to_yaw());
    crate::msg::check_pose("pose.pose", &pose)?;
    Ok((
        stamp(&o.header)?,
        OdometryPose {
            stamp_ns: 0,
            pose,
            twist_covariance: crate::log::ros2::covariance3(&o.twist.covariance),
        },
    ))
}

/// A `sensor_msgs/msg/LaserScan` as mjslam's scan, checked.
fn scan(s: &msgs::LaserScan) -> Result<LaserScan, Problem> {
    let scan = LaserScan {
        stamp_ns: stamp(&s.header)?,
        angle_min: s.angle_min as f64,
        angle_increment: s.angle_increment as f64,
        range_min: s.range_min as f64,
        range_max: s.range_max as f64,
        ranges: s
            .ranges
            .iter()
            .map(|&r| {
                // ROS: outside [range_min, range_max] is no valid return.
                let r = r as f64;
                if r.is_finite() && (r < s.range_min as f64 || r > s.range_max as f64) {
                    f64::INFINITY
                } else {
                    r
                }
            })
            .collect(),
        time_increment: s.time_increment as f64,
        scan_time: s.scan_time as f64,
        angles: None,
    };
    scan.check()?;
    Ok(scan)
}

/// A `sensor_msgs/msg/Imu` as mjslam's reading (the z axis's variances), checked.
fn imu(i: &msgs::Imu) -> Result<crate::msg::Imu, Problem> {
    let v = |v: &msgs::Vector3| [v.x, v.y, v.z];
    // The z axis's variance (a negative first entry: unknown, ROS's convention).
    let var = |c: &[f64; 9]| if c[0] < 0.0 { 0.0 } else { c[8] };
    let reading = crate::msg::Imu {
        stamp_ns: stamp(&i.header)?,
        angular_velocity: v(&i.angular_velocity),
        linear_acceleration: v(&i.linear_acceleration),
        angular_velocity_variance: var(&i.angular_velocity_covariance),
        linear_acceleration_variance: var(&i.linear_acceleration_covariance),
    };
    reading.check()?;
    Ok(reading)
}

/// A header's stamp in ns; an error for a stamp before 1970.
fn stamp(h: &msgs::Header) -> Result<u64, Problem> {
    let ns = h.stamp.ns();
    u64::try_from(ns).map_err(|_| {
        Problem::Format(format!(
            "expected a stamp after 1970, found {}.{:09} s",
            h.stamp.sec, h.stamp.nanosec
        ))
    })
}
