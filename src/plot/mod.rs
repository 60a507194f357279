//! The lecture's figure as a PNG: true, odometry and SLAM paths, true and estimated marks, and
//! 95% error ellipses of the robot and of every mark.
//! The figures are PNGs drawn with plotters, in the embedded DejaVu Sans.

mod grid;
mod map;
mod series;
mod style;
#[cfg(test)]
mod tests;

pub use grid::*;
pub use map::*;
pub use series::*;
use style::*;
