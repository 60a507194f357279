//! The robot's nominal description, read from its URDF (`models/diffbot.urdf`).
//!
//! This is what the estimator believes about the robot: the odometry model takes the wheel radius
//! and the track from here and nowhere else. The simulated robot is generated from the same
//! numbers (see [`crate::sim::mjcf`]), so the two can only differ by the scenario's deliberate
//! perturbations.
//!
//! Every number is checked against what the simulation and the odometry can carry, and a fault
//! is reported against the URDF and its element: a wheel radius in [5 mm, 1 m]
//! ([`WHEEL_RADIUS`]), a wheel width in [1 mm, 1 m], a track in [2 cm, 5 m] ([`TRACK`]) and
//! wider than the wheels, both axles at one height, an encoder resolution of 1 to 10⁷ ticks per
//! revolution ([`TICKS_PER_REVOLUTION`]), other lengths and offsets within 10 m, masses and
//! inertias up to 10⁴; and the parts must stand on the ground: each caster touching the ground
//! the wheels stand on within 10° of level ([`MAX_STANCE_TILT`]), the chassis box and the lidar
//! above it.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Joint and link names the URDF must provide.
pub const LEFT_WHEEL_JOINT: &str = "left_wheel_joint";
pub const RIGHT_WHEEL_JOINT: &str = "right_wheel_joint";
pub const LIDAR_JOINT: &str = "lidar_joint";
pub const BASE_LINK: &str = "base_link";

#[derive(Debug, Error)]
pub enum RobotError {
    #[error("{path}: cannot read the robot description: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: not a valid URDF: {message}")]
    Urdf { path: PathBuf, message: String },
    #[error("{path}: {what}")]
    Structure { path: PathBuf, what: String },
}

/// Inertial properties of one link, in that link's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Inertial {
    /// Centre of mass in the link frame, m.
    pub com: [f64; 3],
    /// Mass, kg.
    pub mass: f64,
    /// Principal moments about the link axes at the centre of mass, kg·m² (no products allowed).
    pub diag_inertia: [f64; 3],
}

/// A solid box, the chassis's collision shape.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxShape {
    pub center: [f64; 3],
    /// Full edge lengths, m.
    pub size: [f64; 3],
}

/// A ball caster: a sphere fixed to the chassis that slides on the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct Caster {
    pub name: String,
    /// Centre in base_link, m.
    pub center: [f64; 3],
    pub radius: f64,
    pub inertial: Inertial,
}

/// One driven wheel.
#[derive(Debug, Clone, PartialEq)]
pub struct Wheel {
    pub joint: String,
    /// Axle position in base_link, m.
    pub position: [f64; 3],
    pub radius: f64,
    pub width: f64,
    pub inertial: Inertial,
    /// Encoder resolution, ticks per wheel revolution.
    pub ticks_per_revolution: u32,
}

/// Everything mjslam needs to know about the differential-drive robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotDescription {
    pub name: String,
    pub source: PathBuf,
    pub chassis: BoxShape,
    pub chassis_inertial: Inertial,
    pub left_wheel: Wheel,
    pub right_wheel: Wheel,
    pub casters: Vec<Caster>,
    /// Lidar origin in base_link, m; the scan plane is horizontal, beam 0 along base x rotated by
    /// `lidar_yaw`.
    pub lidar_position: [f64; 3],
    /// Yaw of the lidar frame relative to base_link, rad.
    pub lidar_yaw: f64,
    pub lidar_inertial: Inertial,
    /// Lidar housing: a cylinder of this radius and length centred on the lidar origin.
    pub lidar_radius: f64,
    pub lidar_length: f64,
}

impl RobotDescription {
    /// The robot as the estimator is told it ([`crate::seam::RobotBelief`]).
    pub fn belief(&self) -> crate::seam::RobotBelief {
        crate::seam::RobotBelief {
            name: self.name.clone(),
            wheel_radius: [self.left_wheel.radius, self.right_wheel.radius],
            track: self.track(),
            ticks_per_revolution: [
                self.left_wheel.ticks_per_revolution,
                self.right_wheel.ticks_per_revolution,
            ],
        }
    }

    /// Distance between the two wheel contact points, m.
    pub fn track(&self) -> f64 {
        (self.left_wheel.position[1] - self.right_wheel.position[1]).abs()
    }

    /// Mean nominal wheel radius, m.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn wheel_radius(&self) -> f64 {
        0.5 * (self.left_wheel.radius + self.right_wheel.radius)
    }

    /// Reads and checks a robot URDF.
    pub fn load(path: &Path) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|cause| RobotError::Io {
            path: path.to_owned(),
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// Parses URDF text; `path` names the file in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, RobotError> {
        // The XML and its root are checked first: urdf-rs's messages for a non-URDF file do not
        // say what was expected.
        let ticks = read_encoders(text, path)?;
        let urdf = urdf_rs::read_from_string(text).map_err(|e| RobotError::Urdf {
            path: path.to_owned(),
            message: crate::scenario::clip(&e.to_string()),
        })?;
        let robot = Reader { urdf: &urdf, path }.description(ticks)?;
        robot.check_ranges()?;
        Ok(robot)
    }

    /// Every length, position, mass and inertia finite and of a size a wheeled robot can have
    /// (MuJoCo ends the process on some absurd values instead of reporting them).
    fn check_ranges(&self) -> Result<(), RobotError> {
        let err = |what: String| RobotError::Structure {
            path: self.source.clone(),
            what,
        };
        let within = |what: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && v > lo && v <= hi {
                Ok(())
            } else {
                Err(err(format!(
                    "{what}: expected a number in ({lo}, {hi}]{unit}, found {v:?}"
                )))
            }
        };
        // A closed range: the sizes the simulation and the odometry can carry.
        let between = |what: &str, v: f64, (lo, hi): (f64, f64), unit: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(err(format!(
                    "{what}: expected a number in [{lo}, {hi}]{unit}, found {v:?}"
                )))
            }
        };
        let position = |what: &str, p: &[f64; 3]| {
            if p.iter().all(|v| v.abs() <= MAX_SIZE) {
                Ok(())
            } else {
                Err(err(format!(
                    "{what}: expected coordinates within ±{MAX_SIZE} m, found {p:?}"
                )))
            }
        };
        let inertial = |link: &str, i: &Inertial| {
            position(&format!("link `{link}` centre of mass"), &i.com)?;
            within(&format!("link `{link}` mass"), i.mass, 0.0, 1e4, " kg")?;
            for d in i.diag_inertia {
                within(&format!("link `{link}` inertia"), d, 0.0, 1e4, " kg·m²")?;
            }
            Ok(())
        };
        for (name, v) in self.chassis.size.iter().enumerate() {
            within(
                &format!("link `{BASE_LINK}` box size [{name}]"),
                *v,
                0.0,
                MAX_SIZE,
                " m",
            )?;
        }
        position(
            &format!("link `{BASE_LINK}` box origin"),
            &self.chassis.center,
        )?;
        inertial(BASE_LINK, &self.chassis_inertial)?;
        for w in [&self.left_wheel, &self.right_wheel] {
            between(
                &format!("joint `{}` wheel radius", w.joint),
                w.radius,
                WHEEL_RADIUS,
                " m",
            )?;
            between(
                &format!("joint `{}` wheel width", w.joint),
                w.width,
                WHEEL_WIDTH,
                " m",
            )?;
            if !(TICKS_PER_REVOLUTION.0..=TICKS_PER_REVOLUTION.1).contains(&w.ticks_per_revolution)
            {
                return Err(err(format!(
                    "<encoder joint=\"{}\">: ticks_per_revolution: expected an integer in [{}, {}], \
                     found {}",
                    w.joint, TICKS_PER_REVOLUTION.0, TICKS_PER_REVOLUTION.1, w.ticks_per_revolution
                )));
            }
            position(&format!("joint `{}` origin", w.joint), &w.position)?;
            inertial(&w.joint, &w.inertial)?;
        }
        for c in &self.casters {
            within(
                &format!("link `{}` radius", c.name),
                c.radius,
                0.0,
                MAX_SIZE,
                " m",
            )?;
            position(&format!("link `{}` origin", c.name), &c.center)?;
            inertial(&c.name, &c.inertial)?;
        }
        position(
            &format!("joint `{LIDAR_JOINT}` origin"),
            &self.lidar_position,
        )?;
        within(
            &format!("joint `{LIDAR_JOINT}` yaw"),
            self.lidar_yaw.abs(),
            -1.0,
            10.0,
            " rad",
        )?;
        within("lidar radius", self.lidar_radius, 0.0, MAX_SIZE, " m")?;
        within("lidar length", self.lidar_length, 0.0, MAX_SIZE, " m")?;
        inertial("lidar", &self.lidar_inertial)?;
        self.check_stance()
    }

    /// That the parts fit together into a robot that stands level on its two wheels and its
    /// casters: the track within [`TRACK`] and wider than the wheels, both axles at one height,
    /// every caster touching the ground the wheels stand on (within [`MAX_STANCE_TILT`] of
    /// level), and the chassis and the lidar above that ground. A fault here is the URDF's, and
    /// is named in it (the simulator would otherwise report the robot tipping or leaving the
    /// floor).
    fn check_stance(&self) -> Result<(), RobotError> {
        let err = |what: String| RobotError::Structure {
            path: self.source.clone(),
            what,
        };
        let (l, r) = (&self.left_wheel, &self.right_wheel);
        let track = self.track();
        if !(TRACK.0..=TRACK.1).contains(&track) {
            return Err(err(format!(
                "joints `{}` and `{}`: the wheels are {track:?} m apart (the track): expected \
                 [{}, {}] m",
                l.joint, r.joint, TRACK.0, TRACK.1
            )));
        }
        let width = 0.5 * (l.width + r.width);
        if track <= width {
            return Err(err(format!(
                "joints `{}` and `{}`: the wheels are {track:?} m apart, less than their width \
                 ({width:?} m): expected wheels that do not overlap",
                l.joint, r.joint
            )));
        }
        if (l.position[2] - r.position[2]).abs() > 1e-3 {
            return Err(err(format!(
                "joints `{}` and `{}`: the axles are at z = {:?} and {:?} m: expected one height \
                 (within 1 mm)",
                l.joint, r.joint, l.position[2], r.position[2]
            )));
        }
        // The ground, in base_link: where the larger wheel touches it.
        let ground = (l.position[2] - l.radius).min(r.position[2] - r.radius);
        for c in &self.casters {
            let gap = c.center[2] - c.radius - ground;
            let lever = (c.center[0] - 0.5 * (l.position[0] + r.position[0])).abs();
            let tilt = gap.abs().atan2(lever);
            if tilt > MAX_STANCE_TILT {
                return Err(err(format!(
                    "link `{}`: the caster's bottom is {:.3} m {} the ground the wheels stand on \
                     (z = {:.3} m in {BASE_LINK}): the robot would stand {:.0}° off level; \
                     expected at most {:.0}° (a caster that fits the wheels)",
                    c.name,
                    gap.abs(),
                    if gap > 0.0 { "above" } else { "below" },
                    ground,
                    tilt.to_degrees(),
                    MAX_STANCE_TILT.to_degrees()
                )));
            }
        }
        let bottom = |center: f64, height: f64| center - 0.5 * height;
        let chassis = bottom(self.chassis.center[2], self.chassis.size[2]);
        if chassis <= ground {
            return Err(err(format!(
                "link `{BASE_LINK}`: the chassis box reaches z = {chassis:.3} m, at or below the \
                 ground the wheels stand on (z = {ground:.3} m): expected it above the ground"
            )));
        }
        let lidar = bottom(self.lidar_position[2], self.lidar_length);
        if lidar <= ground {
            return Err(err(format!(
                "joint `{LIDAR_JOINT}`: the lidar (origin z = {:.3} m, {:.3} m long) reaches \
                 z = {lidar:.3} m, at or below the ground the wheels stand on (z = {ground:.3} m): \
                 expected the lidar above the ground",
                self.lidar_position[2], self.lidar_length
            )));
        }
        Ok(())
    }
}

/// That a robot as an estimator was told it (read from a log, not a URDF) has numbers a URDF
/// could have given ([`WHEEL_RADIUS`], [`TRACK`], [`TICKS_PER_REVOLUTION`]): the field that is
/// not, what was expected and what was found, otherwise.
pub fn check_belief(robot: &crate::seam::RobotBelief) -> Result<(), String> {
    let between = |what: &str, v: f64, (lo, hi): (f64, f64)| {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(format!(
                "robot.{what}: expected a number in [{lo}, {hi}] m, found {v:?}"
            ))
        }
    };
    for (side, r) in ["left", "right"].iter().zip(robot.wheel_radius) {
        between(&format!("wheel_radius ({side})"), r, WHEEL_RADIUS)?;
    }
    between("track", robot.track, TRACK)?;
    let (lo, hi) = TICKS_PER_REVOLUTION;
    for (side, t) in ["left", "right"].iter().zip(robot.ticks_per_revolution) {
        if !(lo..=hi).contains(&t) {
            return Err(format!(
                "robot.ticks_per_revolution ({side}): expected a whole number in [{lo}, {hi}], \
                 found {t}"
            ));
        }
    }
    if robot.name.chars().count() > 200 {
        return Err(format!(
            "robot.name: expected at most 200 characters, found {}",
            robot.name.chars().count()
        ));
    }
    Ok(())
}

/// The wheel radius range, m: what the contacts at the physics step and the encoders' tick
/// counts can carry (a 1e-300 m wheel turns its ticks into numbers beyond any counter).
pub const WHEEL_RADIUS: (f64, f64) = (0.005, 1.0);
/// The wheel width range, m.
pub const WHEEL_WIDTH: (f64, f64) = (0.001, 1.0);
/// The track range (the distance between the wheels), m.
pub const TRACK: (f64, f64) = (0.02, 5.0);
/// Encoder resolutions, ticks per wheel revolution.
pub const TICKS_PER_REVOLUTION: (u32, u32) = (1, 10_000_000);
/// How far off level the casters may hold the robot, rad (10°).
pub const MAX_STANCE_TILT: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The largest length or offset of a robot part, m.
const MAX_SIZE: f64 = 10.0;

/// Deepest element nesting read (a real URDF nests four or five deep): deeper input is refused
/// before the URDF reader, whose recursion would overflow the stack.
const MAX_DEPTH: usize = 64;

struct Reader<'a> {
    urdf: &'a urdf_rs::Robot,
    path: &'a Path,
}

impl Reader<'_> {
    /// A structural error; names echoed from the file are kept to one line.
    fn err(&self, what: impl Into<String>) -> RobotError {
        RobotError::Structure {
            path: self.path.to_owned(),
            what: crate::scenario::one_line(&what.into(), 600),
        }
    }

    fn joint(&self, name: &str) -> Result<&urdf_rs::Joint, RobotError> {
        self.urdf
            .joints
            .iter()
            .find(|j| j.name == name)
            .ok_or_else(|| self.err(format!("expected a joint named `{name}`, found none")))
    }

    fn link(&self, name: &str) -> Result<&urdf_rs::Link, RobotError> {
        self.urdf
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| self.err(format!("expected a link named `{name}`, found none")))
    }

    fn child_of_base(&self, joint: &urdf_rs::Joint) -> Result<&urdf_rs::Link, RobotError> {
        if joint.parent.link != BASE_LINK {
            return Err(self.err(format!(
                "joint `{}`: expected parent link `{BASE_LINK}`, found `{}`",
                joint.name, joint.parent.link
            )));
        }
        self.link(&joint.child.link)
    }

    fn inertial(&self, link: &urdf_rs::Link) -> Result<Inertial, RobotError> {
        let i = &link.inertial;
        let t = &i.inertia;
        if i.mass.value <= 0.0 {
            return Err(self.err(format!("link `{}`: expected a positive mass", link.name)));
        }
        if t.ixy != 0.0 || t.ixz != 0.0 || t.iyz != 0.0 || i.origin.rpy.iter().any(|a| *a != 0.0) {
            return Err(self.err(format!(
                "link `{}`: expected an inertia diagonal in the link frame (zero ixy, ixz, iyz and rpy)",
                link.name
            )));
        }
        let diag = [t.ixx, t.iyy, t.izz];
        let triangle = diag[0] + diag[1] >= diag[2]
            && diag[1] + diag[2] >= diag[0]
            && diag[0] + diag[2] >= diag[1];
        if diag.iter().any(|d| *d <= 0.0) || !triangle {
            return Err(self.err(format!(
                "link `{}`: inertia {diag:?} is not physical (positive, triangle inequality)",
                link.name
            )));
        }
        Ok(Inertial {
            com: *i.origin.xyz,
            mass: i.mass.value,
            diag_inertia: diag,
        })
    }

    fn single_collision<'l>(
        &self,
        link: &'l urdf_rs::Link,
    ) -> Result<&'l urdf_rs::Collision, RobotError> {
        match link.collision.as_slice() {
            [c] => Ok(c),
            other => Err(self.err(format!(
                "link `{}`: expected exactly one <collision>, found {}",
                link.name,
                other.len()
            ))),
        }
    }

    fn wheel(&self, joint_name: &str, ticks: &[(String, u32)]) -> Result<Wheel, RobotError> {
        let joint = self.joint(joint_name)?;
        if !matches!(joint.joint_type, urdf_rs::JointType::Continuous) {
            return Err(self.err(format!("joint `{joint_name}`: expected type `continuous`")));
        }
        if *joint.axis.xyz != [0.0, 1.0, 0.0] || joint.origin.rpy.iter().any(|a| *a != 0.0) {
            return Err(self.err(format!(
                "joint `{joint_name}`: expected axis `0 1 0` and no rotation in its origin"
            )));
        }
        let link = self.child_of_base(joint)?;
        let collision = self.single_collision(link)?;
        let urdf_rs::Geometry::Cylinder { radius, length } = collision.geometry else {
            return Err(self.err(format!(
                "link `{}`: expected a cylinder collision",
                link.name
            )));
        };
        let [roll, pitch, yaw] = *collision.origin.rpy;
        let axis_along_y =
            ((roll.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-6) && pitch == 0.0 && yaw == 0.0;
        if !axis_along_y || collision.origin.xyz.iter().any(|v| *v != 0.0) {
            return Err(self.err(format!(
                "link `{}`: expected the wheel cylinder centred on the joint with rpy `±1.5708 0 0`",
                link.name
            )));
        }
        let ticks_per_revolution = ticks
            .iter()
            .find(|(j, _)| j == joint_name)
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                self.err(format!(
                    "expected <encoder joint=\"{joint_name}\" ticks_per_revolution=\"N\"/>, found none"
                ))
            })?;
        Ok(Wheel {
            joint: joint_name.to_owned(),
            position: *joint.origin.xyz,
            radius,
            width: length,
            inertial: self.inertial(link)?,
            ticks_per_revolution,
        })
    }

    fn description(&self, ticks: Vec<(String, u32)>) -> Result<RobotDescription, RobotError> {
        let base = self.link(BASE_LINK)?;
        let collision = self.single_collision(base)?;
        let urdf_rs::Geometry::Box { size } = &collision.geometry else {
            return Err(self.err(format!("link `{BASE_LINK}`: expected a box collision")));
        };
        if collision.origin.rpy.iter().any(|a| *a != 0.0) {
            return Err(self.err(format!("link `{BASE_LINK}`: expected an unrotated box")));
        }
        let chassis = BoxShape {
            center: *collision.origin.xyz,
            size: **size,
        };

        let left_wheel = self.wheel(LEFT_WHEEL_JOINT, &ticks)?;
        let right_wheel = self.wheel(RIGHT_WHEEL_JOINT, &ticks)?;
        if left_wheel.position[1] <= right_wheel.position[1] {
            return Err(self.err(format!(
                "expected `{LEFT_WHEEL_JOINT}` at +y and `{RIGHT_WHEEL_JOINT}` at -y of {BASE_LINK}"
            )));
        }

        let mut casters = Vec::new();
        for joint in self
            .urdf
            .joints
            .iter()
            .filter(|j| j.name.starts_with("caster"))
        {
            if !matches!(joint.joint_type, urdf_rs::JointType::Fixed) {
                return Err(self.err(format!("joint `{}`: expected a fixed caster", joint.name)));
            }
            let link = self.child_of_base(joint)?;
            let urdf_rs::Geometry::Sphere { radius } = self.single_collision(link)?.geometry else {
                return Err(self.err(format!("link `{}`: expected a sphere collision", link.name)));
            };
            casters.push(Caster {
                name: link.name.clone(),
                center: *joint.origin.xyz,
                radius,
                inertial: self.inertial(link)?,
            });
        }
        if casters.is_empty() {
            return Err(self.err("expected at least one fixed joint named `caster…`, found none"));
        }

        let lidar_joint = self.joint(LIDAR_JOINT)?;
        let [roll, pitch, lidar_yaw] = *lidar_joint.origin.rpy;
        if roll != 0.0 || pitch != 0.0 {
            return Err(self.err(format!(
                "joint `{LIDAR_JOINT}`: expected a level lidar (roll = pitch = 0)"
            )));
        }
        let lidar_link = self.child_of_base(lidar_joint)?;
        let urdf_rs::Geometry::Cylinder {
            radius: lidar_radius,
            length: lidar_length,
        } = self.single_collision(lidar_link)?.geometry
        else {
            return Err(self.err(format!("link `{}`: expected a cylinder", lidar_link.name)));
        };

        Ok(RobotDescription {
            name: self.urdf.name.clone(),
            source: self.path.to_owned(),
            chassis,
            chassis_inertial: self.inertial(base)?,
            left_wheel,
            right_wheel,
            casters,
            lidar_position: *lidar_joint.origin.xyz,
            lidar_yaw,
            lidar_inertial: self.inertial(lidar_link)?,
            lidar_radius,
            lidar_length,
        })
    }
}

/// The line where the element nesting first goes deeper than [`MAX_DEPTH`], if it does: a scan
/// of the tags alone (comments, CDATA, declarations and quoted attribute values skipped), before
/// any XML reader recurses into the text.
fn too_deep(text: &str) -> Option<usize> {
    let b = text.as_bytes();
    let (mut i, mut depth) = (0, 0usize);
    let skip_to = |from: usize, end: &str| {
        text[from..]
            .find(end)
            .map_or(b.len(), |k| from + k + end.len())
    };
    while let Some(k) = text[i..].find('<') {
        i += k;
        let rest = &text[i..];
        if rest.starts_with("<!--") {
            i = skip_to(i, "-->");
        } else if rest.starts_with("<![CDATA[") {
            i = skip_to(i, "]]>");
        } else if rest.starts_with("<!") || rest.starts_with("<?") {
            i = skip_to(i, ">");
        } else if rest.starts_with("</") {
            depth = depth.saturating_sub(1);
            i = skip_to(i, ">");
        } else {
            // An opening tag: to its `>` outside quotes; `/>` closes it at once.
            let mut j = i + 1;
            let mut quote = None;
            while j < b.len() {
                match (quote, b[j]) {
                    (None, q @ (b'"' | b'\'')) => quote = Some(q),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            if j > 0 && j < b.len() && b[j - 1] != b'/' {
                depth += 1;
                if depth > MAX_DEPTH {
                    return Some(text[..i].matches('\n').count() + 1);
                }
            }
            i = j + 1;
        }
        if i >= b.len() {
            break;
        }
    }
    None
}

/// Reads mjslam's `<encoder joint=".." ticks_per_revolution=".."/>` elements, which urdf-rs
/// does not know.
fn read_encoders(text: &str, path: &Path) -> Result<Vec<(String, u32)>, RobotError> {
    if let Some(line) = too_deep(text) {
        return Err(RobotError::Urdf {
            path: path.to_owned(),
            message: format!("line {line}: elements nested more than {MAX_DEPTH} deep"),
        });
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| RobotError::Urdf {
        path: path.to_owned(),
        message: crate::scenario::clip(&e.to_string()),
    })?;
    let root = doc.root_element();
    if !root.has_tag_name("robot") {
        return Err(RobotError::Urdf {
            path: path.to_owned(),
            message: format!(
                "expected a <robot> root element, found <{}>",
                crate::scenario::clip(root.tag_name().name())
            ),
        });
    }
    let mut out = Vec::new();
    for node in root.children().filter(|n| n.has_tag_name("encoder")) {
        let line = doc.text_pos_at(node.range().start).row;
        let structure = |what: String| RobotError::Structure {
            path: path.to_owned(),
            what: crate::scenario::one_line(&format!("line {line}: <encoder>: {what}"), 600),
        };
        let joint = node
            .attribute("joint")
            .ok_or_else(|| structure("expected a `joint` attribute".into()))?;
        let ticks = node
            .attribute("ticks_per_revolution")
            .ok_or_else(|| structure("expected a `ticks_per_revolution` attribute".into()))?;
        let ticks: u32 = ticks.parse().ok().filter(|t| *t > 0).ok_or_else(|| {
            structure(format!(
                "ticks_per_revolution: expected a positive integer, found `{ticks}`"
            ))
        })?;
        out.push((joint.to_owned(), ticks));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nesting_depth_is_measured_by_tags_alone() {
        let nest = |n: usize| format!("{}{}", "<a>".repeat(n), "</a>".repeat(n));
        assert_eq!(too_deep(&nest(MAX_DEPTH)), None);
        assert_eq!(too_deep(&nest(MAX_DEPTH + 1)), Some(1));
        // Self-closing tags, comments, CDATA and quoted `>` do not nest.
        let flat = format!(
            "<?xml version=\"1.0\"?>\n<r>{}<!-- <a><a> --><![CDATA[<a><a>]]><b x=\"a>b\"/></r>",
            "<c/>".repeat(1000)
        );
        assert_eq!(too_deep(&flat), None);
        let deep_line = format!("<r>\n\n{}", nest(100));
        assert_eq!(too_deep(&deep_line), Some(3));
    }
}
