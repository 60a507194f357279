//! The Foxglove messages the log is written in, built from ours: poses, colours, lines, grids.

use super::*;

/// An occupancy grid as Foxglove's `Grid`: one int8 field `occupancy` a cell (`nav_msgs`'s
/// values), rows from the lowest y, its corner at the grid's origin in frame `world`.
pub(super) fn fg_grid(ns: u64, g: &crate::grid::OccupancyGrid) -> fg::Grid {
    use fg::packed_element_field::NumericType;
    fg::Grid {
        timestamp: Some(timestamp(ns)),
        frame_id: "world".into(),
        pose: Some(fg_pose(&Pose2::new(g.origin[0], g.origin[1], 0.0))),
        column_count: g.width,
        cell_size: Some(fg::Vector2 {
            x: g.resolution,
            y: g.resolution,
        }),
        row_stride: g.width,
        cell_stride: 1,
        fields: vec![fg::PackedElementField {
            name: "occupancy".into(),
            offset: 0,
            r#type: NumericType::Int8 as i32,
        }],
        data: g.data.iter().map(|&v| v as u8).collect::<Vec<u8>>().into(),
    }
}

pub(super) fn timestamp(ns: u64) -> fg::Timestamp {
    fg::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

pub(super) fn fg_pose(p: &Pose2) -> fg::Pose {
    let (s, c) = (0.5 * p.theta).sin_cos();
    fg::Pose {
        position: Some(fg::Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        }),
        orientation: Some(fg::Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }),
    }
}

pub(super) fn pose_in_frame(ns: u64, p: &Pose2) -> fg::PoseInFrame {
    fg::PoseInFrame {
        timestamp: Some(timestamp(ns)),
        frame_id: "world".into(),
        pose: Some(fg_pose(p)),
    }
}

pub(super) fn color(r: f64, g: f64, b: f64, a: f64) -> Option<fg::Color> {
    Some(fg::Color { r, g, b, a })
}

pub(super) fn line(
    points: &[(f64, f64)],
    rgba: (f64, f64, f64, f64),
    thickness: f64,
) -> fg::LinePrimitive {
    fg::LinePrimitive {
        r#type: fg::line_primitive::Type::LineStrip as i32,
        pose: Some(fg_pose(&Pose2::default())),
        thickness,
        scale_invariant: false,
        points: points
            .iter()
            .map(|&(x, y)| fg::Point3 { x, y, z: 0.02 })
            .collect(),
        color: color(rgba.0, rgba.1, rgba.2, rgba.3),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}
