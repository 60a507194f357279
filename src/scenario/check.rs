//! The ranges every value of a scenario is checked against, and the checks themselves: errors
//! that name the file, the key and what was expected.

use std::path::Path;

use crate::geometry::FeatureKind;

use super::*;

/// The longest mission, s (a simulated week).
pub const MAX_DURATION: f64 = 604_800.0;
/// The shortest physics step, s: time is kept in integer nanoseconds of steps.
pub const MIN_TIMESTEP: f64 = 1e-5;
/// The most beams of a scenario's lidar.
pub const MAX_BEAMS: u32 = 100_000;
/// The fastest stage rate, Hz.
pub const MAX_RATE: f64 = 1e5;
/// The slowest stage rate, Hz (one reading in 1000 s).
pub const MIN_RATE: f64 = 1e-3;
/// The largest world coordinate, m.
pub(super) const MAX_COORDINATE: f64 = 1e4;

/// The checks of [`LoadedScenario::validate`]: errors that name the file and the key.
pub(super) struct Check<'a> {
    pub(super) path: &'a Path,
}

impl Check<'_> {
    pub(super) fn invalid(&self, key: &str, expected: &str, found: String) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.to_owned(),
            key: key.to_owned(),
            expected: expected.to_owned(),
            found: clip(&found),
        }
    }

    /// A number in (0, max]: every quantity has a physical range, and numbers beyond it
    /// overflow the noise models (1e150 m/√m of slip squares to infinity).
    pub(super) fn positive(
        &self,
        key: &str,
        v: f64,
        max: f64,
        unit: &str,
    ) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 && v <= max {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a number in (0, {max}]{unit}"),
                format!("{:?}", v),
            ))
        }
    }

    /// A stage's rate in [[`MIN_RATE`], [`MAX_RATE`]] Hz: one whose period the nanosecond clock
    /// holds, and that fires at least once in a long mission.
    pub(super) fn rate(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && (MIN_RATE..=MAX_RATE).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a rate in [{MIN_RATE}, {MAX_RATE}] Hz"),
                format!("{v:?}"),
            ))
        }
    }

    /// A number in [0, max].
    pub(super) fn non_negative(
        &self,
        key: &str,
        v: f64,
        max: f64,
        unit: &str,
    ) -> Result<(), ScenarioError> {
        if v.is_finite() && (0.0..=max).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a number in [0, {max}]{unit}"),
                format!("{:?}", v),
            ))
        }
    }

    pub(super) fn at_least(&self, key: &str, v: u32, min: u32) -> Result<(), ScenarioError> {
        if v >= min {
            Ok(())
        } else {
            Err(self.invalid(key, &format!("at least {min}"), v.to_string()))
        }
    }

    pub(super) fn probability_open(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v > 0.0 && v < 1.0 {
            Ok(())
        } else {
            Err(self.invalid(key, "a probability in (0, 1)", format!("{:?}", v)))
        }
    }
}

impl Physics {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("physics.timestep", self.timestep, 0.01, " s")?;
        if self.timestep < MIN_TIMESTEP {
            return Err(c.invalid(
                "physics.timestep",
                &format!("at least {MIN_TIMESTEP} s (and at most 0.01 s: the robot's contacts need small steps)"),
                format!("{:?}", self.timestep),
            ));
        }
        Ok(())
    }
}

impl Perturbation {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        for (key, v) in [
            (
                "perturbation.left_wheel_radius_scale",
                self.left_wheel_radius_scale,
            ),
            (
                "perturbation.right_wheel_radius_scale",
                self.right_wheel_radius_scale,
            ),
            ("perturbation.track_scale", self.track_scale),
        ] {
            if !(v.is_finite() && (0.5..=1.5).contains(&v)) {
                return Err(c.invalid(key, "a scale between 0.5 and 1.5", format!("{:?}", v)));
            }
        }
        Ok(())
    }
}

impl Route {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        if self.waypoints.is_empty() {
            return Err(c.invalid(
                "route.waypoints",
                "at least one [x, y] waypoint",
                "none".into(),
            ));
        }
        if let Some(i) = self
            .waypoints
            .iter()
            .position(|w| w.iter().any(|v| !v.is_finite() || v.abs() > MAX_COORDINATE))
        {
            return Err(c.invalid(
                &format!("route.waypoints[{i}]"),
                &format!("coordinates within ±{MAX_COORDINATE} m"),
                format!("{:?}", self.waypoints[i]),
            ));
        }
        c.at_least("route.laps", self.laps, 1)
    }
}

impl Control {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("control.rate", self.rate)?;
        c.positive("control.speed", self.speed, 10.0, " m/s")?;
        c.positive("control.lookahead", self.lookahead, 100.0, " m")?;
        c.positive("control.max_turn_rate", self.max_turn_rate, 100.0, " rad/s")?;
        c.positive(
            "control.max_acceleration",
            self.max_acceleration,
            100.0,
            " m/s²",
        )?;
        c.positive("control.tolerance", self.tolerance, 100.0, " m")
    }
}

impl Encoders {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("encoders.rate", self.rate)?;
        c.non_negative("encoders.slip_std", self.slip_std, 1.0, " m/√m")?;
        c.non_negative(
            "encoders.tick_noise_std",
            self.tick_noise_std,
            1e4,
            " ticks",
        )?;
        c.non_negative(
            "encoders.lateral_slip_std",
            self.lateral_slip_std,
            1.0,
            " s^(3/2)",
        )
    }
}

impl Imu {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("imu.rate", self.rate)?;
        for (i, v) in self.position.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 10.0) {
                return Err(c.invalid(
                    &format!("imu.position[{i}]"),
                    "a number within ±10 m (on the robot)",
                    format!("{v:?}"),
                ));
            }
        }
        for (name, m) in [("gyro", self.gyro.model()), ("accel", self.accel.model())] {
            let key = |k: &str| format!("imu.{name}.{k}");
            // Bounds past any MEMS part's, and under what squares to infinity.
            c.non_negative(&key("noise_density"), m.noise_density, 10.0, "")?;
            c.non_negative(&key("bias_instability"), m.bias_instability, 10.0, "")?;
            c.positive(
                &key("bias_correlation_time"),
                m.bias_correlation_time,
                1e7,
                " s",
            )?;
            c.non_negative(&key("random_walk"), m.random_walk, 10.0, "")?;
            c.non_negative(&key("turn_on_bias"), m.turn_on_bias, 10.0, "")?;
            c.non_negative(&key("scale_factor"), m.scale_factor, 0.5, " (a fraction)")?;
            c.non_negative(&key("misalignment"), m.misalignment, 0.5, " rad")?;
            if let Some(floor) = m.floor_above_instability() {
                return Err(c.invalid(
                    &key("bias_instability"),
                    &format!(
                        "at least {floor:.3e}, the least Allan deviation that noise_density and \
                         random_walk give on their own (the bias instability is the minimum)"
                    ),
                    format!("{:?}", m.bias_instability),
                ));
            }
        }
        Ok(())
    }
}

impl Lidar {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("lidar.rate", self.rate)?;
        if self.beams < 2 || self.beams > MAX_BEAMS {
            return Err(c.invalid(
                "lidar.beams",
                &format!("between 2 and {MAX_BEAMS}"),
                self.beams.to_string(),
            ));
        }
        if !(self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err(c.invalid(
                "lidar.fov_deg",
                "a field of view in (0, 360]",
                format!("{:?}", self.fov_deg),
            ));
        }
        c.positive("lidar.max_range", self.max_range, 1000.0, " m")?;
        c.non_negative("lidar.min_range", self.min_range, 1000.0, " m")?;
        if self.min_range >= self.max_range {
            return Err(c.invalid(
                "lidar.min_range",
                &format!("less than lidar.max_range ({})", self.max_range),
                format!("{:?}", self.min_range),
            ));
        }
        c.non_negative("lidar.range_noise_std", self.range_noise_std, 10.0, " m")?;
        c.non_negative(
            "lidar.range_noise_per_m",
            self.range_noise_per_m,
            1.0,
            " m per m",
        )?;
        if let Some(v) = self.belief.range_noise_std {
            c.non_negative("lidar.belief.range_noise_std", v, 10.0, " m")?;
        }
        if let Some(v) = self.belief.range_noise_per_m {
            c.non_negative("lidar.belief.range_noise_per_m", v, 1.0, " m per m")?;
        }
        if !(0.0..=1.0).contains(&self.dropout_probability) {
            return Err(c.invalid(
                "lidar.dropout_probability",
                "a probability in [0, 1]",
                format!("{:?}", self.dropout_probability),
            ));
        }
        for (i, &[a, b]) in self.outages.iter().enumerate() {
            if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= MAX_DURATION) {
                return Err(c.invalid(
                    &format!("lidar.outages[{i}]"),
                    &format!("[start, end] s with 0 ≤ start < end ≤ {MAX_DURATION}"),
                    format!("{:?}", [a, b]),
                ));
            }
        }
        Ok(())
    }
}

impl Lines {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("lines.range_gap", self.range_gap, 100.0, " m")?;
        c.positive("lines.split_distance", self.split_distance, 10.0, " m")?;
        c.positive("lines.min_length", self.min_length, 1000.0, " m")?;
        // Positive: they keep every line's covariance positive definite, also from a noiseless
        // lidar's perfect fit.
        c.positive("lines.rho_std", self.rho_std, 100.0, " m")?;
        c.positive(
            "lines.alpha_std",
            self.alpha_std,
            std::f64::consts::PI,
            " rad",
        )?;
        if !(0.0..1.0).contains(&self.residual_confidence) {
            return Err(c.invalid(
                "lines.residual_confidence",
                "a probability in [0, 1)",
                format!("{:?}", self.residual_confidence),
            ));
        }
        c.at_least("lines.min_points", self.min_points, 3)
    }
}

impl Marks {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("marks.max_range", self.max_range, 1000.0, " m")?;
        c.positive("marks.radius", self.radius, 100.0, " m")?;
        if let Some(r) = self.radius_max {
            c.positive("marks.radius_max", r, 100.0, " m")?;
            if r < self.radius {
                return Err(c.invalid(
                    "marks.radius_max",
                    &format!("at least marks.radius ({} m)", self.radius),
                    format!("{:?}", r),
                ));
            }
        }
        c.positive("marks.cluster_gap", self.cluster_gap, 100.0, " m")?;
        c.positive("marks.max_width", self.max_width, 1000.0, " m")?;
        c.positive("marks.max_fit_residual", self.max_fit_residual, 100.0, " m")?;
        c.at_least("marks.min_points", self.min_points, 2)?;
        c.positive(
            "marks.bearing_std",
            self.bearing_std,
            std::f64::consts::PI,
            " rad",
        )?;
        c.positive("marks.range_std", self.range_std, 100.0, " m")?;
        if let Some(s) = self.radius_std {
            c.positive(
                "marks.radius_std",
                s,
                self.radius,
                " m (at most marks.radius)",
            )?;
            if self.radius_max.is_some() {
                return Err(c.invalid(
                    "marks.radius_std",
                    "unset when marks.radius_max is set (the detector fits the radius then)",
                    format!("{:?}", s),
                ));
            }
        }
        c.positive("marks.min_incidence", self.min_incidence, 1.0, "")
    }
}

impl crate::grid::GridSettings {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("grid.resolution", self.resolution, 1.0, " m")?;
        if self.resolution < 0.005 {
            return Err(c.invalid(
                "grid.resolution",
                "at least 0.005 m (and at most 1 m)",
                format!("{:?}", self.resolution),
            ));
        }
        c.non_negative("grid.tolerance", self.tolerance, 10.0, " m")?;
        if !(self.hit_probability > 0.5 && self.hit_probability < 1.0) {
            return Err(c.invalid(
                "grid.hit_probability",
                "a probability in (0.5, 1): a return is evidence of an obstacle",
                format!("{:?}", self.hit_probability),
            ));
        }
        if !(self.miss_probability > 0.0 && self.miss_probability < 0.5) {
            return Err(c.invalid(
                "grid.miss_probability",
                "a probability in (0, 0.5): a beam through a cell is evidence of free space",
                format!("{:?}", self.miss_probability),
            ));
        }
        if let Some(r) = self.clear_range {
            c.non_negative("grid.clear_range", r, 1000.0, " m")?;
        }
        Ok(())
    }
}

impl Gate {
    pub(super) fn validate(&self, c: &Check, key: &str) -> Result<(), ScenarioError> {
        match *self {
            Gate::Probability(p) => c.probability_open(&format!("{key}.probability"), p),
            Gate::D2(v) => c.positive(&format!("{key}.d2"), v, 1e12, ""),
        }
    }
}

impl SlamSettings {
    pub(super) fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.probability_open("slam.association_confidence", self.association_confidence)?;
        c.probability_open("slam.new_feature_confidence", self.new_feature_confidence)?;
        if self.new_feature_confidence < self.association_confidence {
            return Err(c.invalid(
                "slam.new_feature_confidence",
                &format!(
                    "at least slam.association_confidence ({})",
                    self.association_confidence
                ),
                format!("{:?}", self.new_feature_confidence),
            ));
        }
        if let Some(d) = self.duplicate_confidence {
            c.probability_open("slam.duplicate_confidence", d)?;
            if d > self.new_feature_confidence {
                return Err(c.invalid(
                    "slam.duplicate_confidence",
                    &format!(
                        "at most slam.new_feature_confidence ({})",
                        self.new_feature_confidence
                    ),
                    format!("{:?}", d),
                ));
            }
        }
        c.at_least("slam.min_observations", self.min_observations, 1)?;
        if !(1..=50).contains(&self.iterations) {
            return Err(c.invalid(
                "slam.iterations",
                "a whole number in [1, 50]",
                self.iterations.to_string(),
            ));
        }
        if self.iterations > 1 && self.update != Update::Batch {
            return Err(c.invalid(
                "slam.iterations",
                "1 with update = \"sequential\" (the iterated update is the batch one)",
                self.iterations.to_string(),
            ));
        }
        if self.iterations > 1 && self.linearization != Linearization::Standard {
            return Err(c.invalid(
                "slam.iterations",
                "1 with linearization other than \"standard\" (FEJ and OC fix the Jacobians the iterations would move)",
                self.iterations.to_string(),
            ));
        }
        c.positive("slam.large_variance", self.large_variance, 1e12, " m²")?;
        c.positive(
            "slam.unconfirmed_timeout",
            self.unconfirmed_timeout,
            MAX_DURATION,
            " s",
        )?;
        self.line_gate.validate(c, "slam.line_gate")?;
        if let Some(g) = &self.line_new_gate {
            g.validate(c, "slam.line_new_gate")?;
        }
        if let Some(g) = &self.identified_gate {
            g.validate(c, "slam.identified_gate")?;
        }
        if self.features.is_empty() {
            return Err(c.invalid(
                "slam.features",
                "at least one of \"points\", \"lines\"",
                "[]".into(),
            ));
        }
        if self.mode == SlamMode::Localization && !self.features.contains(&FeatureKind::Line) {
            return Err(c.invalid(
                "slam.mode",
                "`slam` unless slam.features includes \"lines\" (localization uses the true wall lines)",
                "`localization`".into(),
            ));
        }
        Ok(())
    }
}
