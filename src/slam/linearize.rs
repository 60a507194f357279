//! The linearized measurement of a feature: the innovation and the Jacobians where the
//! filter's [`Linearization`] puts them.

use nalgebra::{Matrix2, Vector2};

use super::*;
use crate::geometry::{Pose2, line_coordinate, wrap_angle};

impl Slam {
    /// The linearized measurement `z` of feature `i`: the innovation at the current estimate,
    /// the Jacobians where the filter's [`Linearization`] puts them.
    pub fn linearize(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Innovation {
        self.linearize_with(i, sensor, z, r, None)
    }

    /// [`Self::linearize`] for a detection whose (range, bearing) moves by `gain` per m of
    /// the pole's radius (`∂z/∂r`, [`crate::msg::RadiusGain`]): for a feature with a radius
    /// offset δ ([`crate::slam::ekf::Feature::radius`]) the prediction is `h(x, m) − gain δ`
    /// and `∂h/∂δ = −gain` (None: straight along the ray, (1, 0)).
    pub fn linearize_with(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        gain: Option<Vector2<f64>>,
    ) -> Innovation {
        let mut inn = self.linearize_standard(i, sensor, z, r);
        if let Some((delta, _)) = self.ekf.radius_offset(i) {
            let g = gain.unwrap_or_else(|| Vector2::new(1.0, 0.0));
            inn.nu += g * delta;
            inn.nu.y = wrap_angle(inn.nu.y);
            inn.hd = -g;
        }
        match self.ekf.linearization() {
            Linearization::Standard => {}
            Linearization::Fej | Linearization::Ideal => {
                // Jacobians at the propagated pose and the feature's first estimate, in the
                // representation of the current prediction (a line seen from the other side of
                // its normal flips ρ's row).
                let x = self.ekf.propagated_pose();
                let f = &self.ekf.features()[i];
                let (hx, hm, flip) = match f.kind {
                    FeatureKind::Point => {
                        let (_, hx, hm) = point::observe(&x, sensor, &f.first);
                        (hx, hm, false)
                    }
                    FeatureKind::Line => {
                        let (h_first, hx, hm) = line::observe(&x, sensor, &f.first);
                        let (h_now, ..) =
                            line::observe(&self.ekf.pose(), sensor, &self.ekf.feature(i));
                        let (_, flip_now) = line::innovation(z, &h_now);
                        let other_side =
                            wrap_angle(h_first.y - h_now.y).abs() > std::f64::consts::FRAC_PI_2;
                        (hx, hm, flip_now != other_side)
                    }
                };
                inn.hx = hx;
                inn.hm = hm;
                if flip {
                    inn.hx.row_mut(0).neg_mut();
                    inn.hm.row_mut(0).neg_mut();
                }
            }
            Linearization::Oc => {
                // H* = H (I − N (NᵀN)⁻¹ Nᵀ) over the pose and feature blocks.
                let (nr, nm) = self.ekf.null_space(i);
                let mut n = nalgebra::SMatrix::<f64, 5, 3>::zeros();
                n.fixed_view_mut::<3, 3>(0, 0).copy_from(&nr);
                n.fixed_view_mut::<2, 3>(3, 0).copy_from(&nm);
                let mut h = nalgebra::SMatrix::<f64, 2, 5>::zeros();
                h.fixed_view_mut::<2, 3>(0, 0).copy_from(&inn.hx);
                h.fixed_view_mut::<2, 2>(0, 3).copy_from(&inn.hm);
                let ntn = n.transpose() * n;
                if let Some(inv) = ntn.try_inverse() {
                    let h = h - h * n * inv * n.transpose();
                    inn.hx = h.fixed_view::<2, 3>(0, 0).into_owned();
                    inn.hm = h.fixed_view::<2, 2>(0, 3).into_owned();
                }
            }
        }
        inn
    }

    /// The linearized measurement `z` of feature `i` at the current estimate.
    pub(super) fn linearize_standard(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Innovation {
        let x = self.ekf.pose();
        let f = self.ekf.feature(i);
        match self.ekf.features()[i].kind {
            FeatureKind::Point => {
                let (h, hx, hm) = point::observe(&x, sensor, &f);
                Innovation {
                    nu: Vector2::new(z.x - h.x, wrap_angle(z.y - h.y)),
                    hx,
                    hm,
                    hd: Vector2::zeros(),
                    r: *r,
                    shared: None,
                }
            }
            FeatureKind::Line => {
                let (h, mut hx, mut hm) = line::observe(&x, sensor, &f);
                let (nu, flip) = line::innovation(z, &h);
                if flip {
                    hx.row_mut(0).neg_mut();
                    hm.row_mut(0).neg_mut();
                }
                Innovation {
                    nu,
                    hx,
                    hm,
                    hd: Vector2::zeros(),
                    r: *r,
                    shared: None,
                }
            }
        }
    }

    /// Where an observed segment's end points fall along line feature `i`, from the current
    /// pose estimate.
    pub(super) fn span(&self, i: usize, sensor: &Pose2, ends: [[f64; 2]; 2]) -> [f64; 2] {
        let s = self.ekf.pose().oplus(sensor);
        let phi = self.ekf.feature(i).y;
        ends.map(|e| line_coordinate(phi, s.transform_point(e)))
    }
}
