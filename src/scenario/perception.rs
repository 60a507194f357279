//! `[marks]` and `[lines]`: the perception front end's settings.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Finding marks (poles) in a scan: clusters of returns of about a pole's size.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Marks {
    /// Only poles whose centre is within this range are reported, m (default 2.5): the
    /// lecture's limited sensing range, which makes the map grow as the robot drives.
    pub max_range: f64,
    /// Radius of the poles, m (default 0.08): the detector fits a circle of this radius.
    pub radius: f64,
    /// Poles of varied radius (tree trunks): when set, the detector fits the radius too,
    /// within [`radius`, `radius_max`] m (default: unset, every pole has `radius`).
    pub radius_max: Option<f64>,
    /// Adjacent returns further apart than this belong to different clusters, m (default 0.15).
    pub cluster_gap: f64,
    /// A cluster wider than this is not a pole (a wall, say), m (default 0.3).
    pub max_width: f64,
    /// Fewest returns a cluster needs to count as a pole (default 3): fewer cannot fix both
    /// coordinates of the centre.
    pub min_points: u32,
    /// A cluster whose returns' RMS distance from the fitted circle exceeds this (plus twice
    /// the lidar's range noise) is not a pole, m (default 0.01).
    pub max_fit_residual: f64,
    /// A bearing noise floor added to the fit's own covariance, rad (default 0.001).
    pub bearing_std: f64,
    /// A range noise floor added to the fit's own covariance, m (default 0.001).
    pub range_std: f64,
    /// Smallest |cos| of a beam's incidence on the pole that the fit's weights count, 0–1
    /// (default 0.3): a return near the pole's edge moves little off the circle with range
    /// noise, so its weight grows as 1/cos², but the linear model behind that weight holds only
    /// within a few mm of the edge. Thin poles seen by three or four beams need more (the
    /// orchard's 5 cm poles: 0.5; `perception::marks`).
    pub min_incidence: f64,
    /// The spread (σ) of the poles' radii about `radius`, m (default: unset). When set, the
    /// detector reports how its fitted centre moves with the radius, and the SLAM keeps each
    /// pole's radius offset in its state (prior N(0, radius_std²)), so that a pole thicker or
    /// thinner than `radius` does not bias every sighting of it along the ray (README of 18f6fbd "The
    /// forest"). Not with `radius_max` (the detector fits the radius itself then) nor with
    /// `[slam] association = "jcbb"`.
    pub radius_std: Option<f64>,
}

impl Default for Marks {
    fn default() -> Self {
        Self {
            max_range: 2.5,
            radius: 0.08,
            radius_max: None,
            cluster_gap: 0.15,
            max_width: 0.3,
            min_points: 3,
            max_fit_residual: 0.01,
            bearing_std: 0.001,
            range_std: 0.001,
            min_incidence: 0.3,
            radius_std: None,
        }
    }
}

/// Split-and-merge line extraction (see `perception::lines`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Lines {
    /// Neighbouring returns further apart than this start a new run, m (default 0.25).
    pub range_gap: f64,
    /// A segment is split while a point lies further than this from its chord, and merged with
    /// its neighbour while their joint fit stays within it, m (default 0.06: well above the
    /// range noise, or noise alone splits walls).
    pub split_distance: f64,
    /// Fewest returns in a line (default 15).
    pub min_points: u32,
    /// Shortest line, m (default 0.8): shorter segments are too easily bent by a corner's or a
    /// door edge's returns.
    pub min_length: f64,
    /// A ρ noise floor added to the propagated covariance, m (default 0.002).
    pub rho_std: f64,
    /// An α noise floor added to the propagated covariance, rad (default 0.002).
    pub alpha_std: f64,
    /// Segments whose residuals fail a χ²(N − 2) test at this probability are dropped (bent
    /// round a corner or a door edge); 0 (default) keeps them.
    pub residual_confidence: f64,
}

impl Default for Lines {
    fn default() -> Self {
        Self {
            range_gap: 0.25,
            split_distance: 0.06,
            min_points: 15,
            min_length: 0.8,
            rho_std: 0.002,
            alpha_std: 0.002,
            residual_confidence: 0.0,
        }
    }
}
