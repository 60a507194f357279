//! The ROS 2 messages the ros2-profile MCAP carries, as serde structs whose field order is the
//! `.msg` definitions' (CDR has no field names: the order is the format). The definitions
//! themselves, as the MCAP's `ros2msg` schemas carry them, are in `msgs/*.msg` (written by
//! `scripts/gen-ros2-msgs` from the ROS 2 Humble type store of `rosbags`).

// The fields are the ROS 2 messages' own, in their `.msg` order and under their names; their
// meaning is the ROS 2 definition's (`msgs/*.msg`).
#![allow(missing_docs)]

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A message type: its ROS 2 name and its complete `ros2msg` definition.
pub trait Ros2Message: Serialize {
    const NAME: &'static str;
    const DEFINITION: &'static str;
}

macro_rules! message {
    ($ty:ty, $name:literal, $file:literal) => {
        impl Ros2Message for $ty {
            const NAME: &'static str = $name;
            const DEFINITION: &'static str = include_str!(concat!("msgs/", $file));
        }
    };
}

message!(
    LaserScan,
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs__LaserScan.msg"
);
message!(
    JointState,
    "sensor_msgs/msg/JointState",
    "sensor_msgs__JointState.msg"
);
message!(Odometry, "nav_msgs/msg/Odometry", "nav_msgs__Odometry.msg");
message!(Imu, "sensor_msgs/msg/Imu", "sensor_msgs__Imu.msg");
message!(
    TfMessage,
    "tf2_msgs/msg/TFMessage",
    "tf2_msgs__TFMessage.msg"
);
message!(
    PoseWithCovarianceStamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs__PoseWithCovarianceStamped.msg"
);
message!(
    MarkerArray,
    "visualization_msgs/msg/MarkerArray",
    "visualization_msgs__MarkerArray.msg"
);
message!(Record, "mjslam_msgs/msg/Record", "mjslam_msgs__Record.msg");
message!(
    OccupancyGrid,
    "nav_msgs/msg/OccupancyGrid",
    "nav_msgs__OccupancyGrid.msg"
);

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

/// `builtin_interfaces/Time` (and `Duration`, the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn ns(&self) -> i128 {
        self.sec as i128 * 1_000_000_000 + self.nanosec as i128
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(ns: u64, frame_id: &str) -> Self {
        Self {
            stamp: Time::from_ns(ns),
            frame_id: frame_id.into(),
        }
    }
}

/// `geometry_msgs/Point` and `Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` about z.
    pub fn yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The rotation's angle about z (of a quaternion about z).
    pub fn to_yaw(&self) -> f64 {
        2.0 * self.z.atan2(self.w)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    /// Row-major 6×6 over (x, y, z, roll, pitch, yaw).
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    pub header: Header,
    pub orientation: Quaternion,
    pub orientation_covariance: [f64; 9],
    pub angular_velocity: Vector3,
    pub angular_velocity_covariance: [f64; 9],
    pub linear_acceleration: Vector3,
    pub linear_acceleration_covariance: [f64; 9],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker` (Humble's, with the texture and mesh-file fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    pub lifetime: Time,
    pub frame_locked: bool,
    pub points: Vec<Vector3>,
    pub colors: Vec<ColorRgba>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UvCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const ADD: i32 = 0;
    pub const DELETEALL: i32 = 3;

    /// An empty marker of `kind` in `frame_id` at `ns`: identity pose, white, forever.
    pub fn new(ns: u64, frame_id: &str, namespace: &str, id: i32, kind: i32) -> Self {
        Self {
            header: Header::new(ns, frame_id),
            ns: namespace.into(),
            id,
            kind,
            action: Self::ADD,
            pose: Pose {
                position: Vector3::default(),
                orientation: Quaternion::yaw(0.0),
            },
            scale: Vector3 {
                x: 1.0,
                y: 1.0,
                z: 1.0,
            },
            color: ColorRgba {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            },
            lifetime: Time::default(),
            frame_locked: false,
            points: Vec::new(),
            colors: Vec::new(),
            texture_resource: String::new(),
            texture: CompressedImage::default(),
            uv_coordinates: Vec::new(),
            text: String::new(),
            mesh_resource: String::new(),
            mesh_file: MeshFile::default(),
            mesh_use_embedded_materials: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// `mjslam_msgs/msg/Record`: one of our own records as JSON (see `msgs/mjslam_msgs__Record.msg`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub stamp: Time,
    pub json: String,
}

/// The message as CDR: little-endian, after the 4-byte encapsulation header `00 01 00 00`.
pub fn to_cdr<T: Serialize>(msg: &T) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)
}

/// A CDR message (with its encapsulation header) as `T`.
pub fn from_cdr<T: for<'de> Deserialize<'de>>(data: &[u8]) -> Result<T, cdr::Error> {
    cdr::deserialize(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_has_the_encapsulation_header_and_aligns_each_field_to_its_size() {
        // Header { stamp { sec 1, nanosec 2 }, frame_id "ab" }: i32, u32, then the string's
        // u32 length 3 (with its NUL), "ab\0".
        let h = Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "ab".into(),
        };
        let bytes = to_cdr(&h).unwrap();
        assert_eq!(
            bytes,
            [
                0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0
            ]
        );
        // A float64 after the 3-byte string starts at the next multiple of 8 from the data's
        // start (the byte after the encapsulation header): 4 + 4 + 4 + 3 = 15 → 16.
        let p = PoseWithCovarianceStamped {
            header: h,
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Vector3 {
                        x: 1.5,
                        y: 0.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::yaw(0.0),
                },
                covariance: [0.0; 36],
            },
        };
        let bytes = to_cdr(&p).unwrap();
        assert_eq!(&bytes[4 + 16..4 + 24], &1.5f64.to_le_bytes());
        assert_eq!(bytes.len(), 4 + 16 + 7 * 8 + 36 * 8);
        let back: PoseWithCovarianceStamped = from_cdr(&bytes).unwrap();
        assert_eq!(back, p);
    }
}
