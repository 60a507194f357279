//! `/odometry` in protobuf: [`OdometryReading`] at the encoders' 100 Hz, the MCAP's busiest
//! topic of our own. As JSON its 15 floats in shortest round-trip form were 448 bytes a message,
//! 37% of the MCAP's bytes and ~30% of its writer's CPU; this encoding is ~165 bytes and the
//! same numbers bit for bit.
//!
//! The schema the MCAP carries (a `FileDescriptorSet`, built by [`schema`]) is, as `.proto`:
//!
//! ```proto
//! syntax = "proto2";
//! package mjslam;
//! // One encoder reading's odometry.
//! message OdometryRecord {
//!   optional uint64 stamp_ns = 1;       // the reading's time, ns
//!   optional OdometryDelta delta = 2;   // the increment since the previous reading; absent at the first
//!   optional Pose2 pose = 3;            // the odometry-only pose after it
//! }
//! message OdometryDelta {
//!   optional uint64 start_ns = 1;       // the earlier reading's time
//!   optional uint64 stamp_ns = 2;       // the later reading's time
//!   optional double dx = 3;             // m, in the earlier pose's frame
//!   optional double dy = 4;
//!   optional double dtheta = 5;         // rad
//!   repeated double covariance = 6 [packed = true];  // of (dx, dy, dtheta), 3×3 row-major
//! }
//! message Pose2 {
//!   optional double x = 1;              // m
//!   optional double y = 2;
//!   optional double theta = 3;          // rad
//! }
//! ```
//!
//! proto2, so every field is written when set, zeros included: proto3 leaves out a field
//! equal to 0, and `-0.0 == 0.0`, so a −0.0 would come back as +0.0 and replay would no longer
//! be bit-identical. Every field is required in practice: [`decode`] names the one missing.

use std::sync::OnceLock;

use anyhow::{Result, anyhow, bail};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, FieldDescriptorProto, FieldOptions, FileDescriptorProto, FileDescriptorSet,
};

use crate::geometry::Pose2;
use crate::msg::OdometryDelta;
use crate::run::OdometryReading;

/// The schema's name (the MCAP schema record's, and the message's full name).
pub const ODOMETRY_SCHEMA: &str = "mjslam.OdometryRecord";

#[derive(Clone, PartialEq, prost::Message)]
struct OdometryMsg {
    #[prost(uint64, optional, tag = "1")]
    stamp_ns: Option<u64>,
    #[prost(message, optional, tag = "2")]
    delta: Option<DeltaMsg>,
    #[prost(message, optional, tag = "3")]
    pose: Option<PoseMsg>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct DeltaMsg {
    #[prost(uint64, optional, tag = "1")]
    start_ns: Option<u64>,
    #[prost(uint64, optional, tag = "2")]
    stamp_ns: Option<u64>,
    #[prost(double, optional, tag = "3")]
    dx: Option<f64>,
    #[prost(double, optional, tag = "4")]
    dy: Option<f64>,
    #[prost(double, optional, tag = "5")]
    dtheta: Option<f64>,
    #[prost(double, repeated, packed = "true", tag = "6")]
    covariance: Vec<f64>,
}

#[derive(Clone, PartialEq, prost::Message)]
struct PoseMsg {
    #[prost(double, optional, tag = "1")]
    x: Option<f64>,
    #[prost(double, optional, tag = "2")]
    y: Option<f64>,
    #[prost(double, optional, tag = "3")]
    theta: Option<f64>,
}

/// `rec` in the protobuf encoding, appended to `buf`.
pub fn encode(rec: &OdometryReading, buf: &mut Vec<u8>) {
    let msg = message(rec);
    buf.reserve(msg.encoded_len());
    msg.encode_raw(buf);
}

/// So that the MCAP writes it as it writes Foxglove's messages (`McapSink::proto`).
impl foxglove::Encode for OdometryReading {
    type Error = prost::EncodeError;

    fn get_schema() -> Option<foxglove::Schema> {
        Some(foxglove::Schema::new(ODOMETRY_SCHEMA, "protobuf", schema()))
    }

    fn get_message_encoding() -> String {
        "protobuf".to_string()
    }

    fn encode(&self, buf: &mut impl prost::bytes::BufMut) -> Result<(), prost::EncodeError> {
        message(self).encode(buf)
    }
}

fn message(rec: &OdometryReading) -> OdometryMsg {
    OdometryMsg {
        stamp_ns: Some(rec.stamp_ns),
        delta: rec.delta.as_ref().map(|d| DeltaMsg {
            start_ns: Some(d.start_ns),
            stamp_ns: Some(d.stamp_ns),
            dx: Some(d.dx),
            dy: Some(d.dy),
            dtheta: Some(d.dtheta),
            covariance: d.covariance.as_flattened().to_vec(),
        }),
        pose: Some(PoseMsg {
            x: Some(rec.pose.x),
            y: Some(rec.pose.y),
            theta: Some(rec.pose.theta),
        }),
    }
}

/// One `/odometry` message read back; the error names what is wrong with it.
pub fn decode(data: &[u8]) -> Result<OdometryReading> {
    let msg = OdometryMsg::decode(data).map_err(|e| anyhow!("not an {ODOMETRY_SCHEMA}: {e}"))?;
    let need = |v: Option<f64>, name: &str| v.ok_or_else(|| anyhow!("no {name}"));
    let delta = match msg.delta {
        None => None,
        Some(d) => {
            let Ok(c) = <[f64; 9]>::try_from(d.covariance.as_slice()) else {
                bail!(
                    "delta.covariance has {} values, expected 9 (3×3, row-major)",
                    d.covariance.len()
                );
            };
            Some(OdometryDelta {
                start_ns: d.start_ns.ok_or_else(|| anyhow!("no delta.start_ns"))?,
                stamp_ns: d.stamp_ns.ok_or_else(|| anyhow!("no delta.stamp_ns"))?,
                dx: need(d.dx, "delta.dx")?,
                dy: need(d.dy, "delta.dy")?,
                dtheta: need(d.dtheta, "delta.dtheta")?,
                covariance: [[c[0], c[1], c[2]], [c[3], c[4], c[5]], [c[6], c[7], c[8]]],
            })
        }
    };
    let p = msg.pose.ok_or_else(|| anyhow!("no pose"))?;
    Ok(OdometryReading {
        stamp_ns: msg.stamp_ns.ok_or_else(|| anyhow!("no stamp_ns"))?,
        delta,
        pose: Pose2 {
            x: need(p.x, "pose.x")?,
            y: need(p.y, "pose.y")?,
            theta: need(p.theta, "pose.theta")?,
        },
    })
}

/// The first of `rec`'s numbers that is not finite (NaN or ±∞), by field name, with its value.
pub fn non_finite(rec: &OdometryReading) -> Option<(&'static str, f64)> {
    const COVARIANCE: [&str; 9] = [
        "delta.covariance[0]",
        "delta.covariance[1]",
        "delta.covariance[2]",
        "delta.covariance[3]",
        "delta.covariance[4]",
        "delta.covariance[5]",
        "delta.covariance[6]",
        "delta.covariance[7]",
        "delta.covariance[8]",
    ];
    let p = &rec.pose;
    let pose = [("pose.x", p.x), ("pose.y", p.y), ("pose.theta", p.theta)];
    let delta = rec.delta.iter().flat_map(|d| {
        [
            ("delta.dx", d.dx),
            ("delta.dy", d.dy),
            ("delta.dtheta", d.dtheta),
        ]
        .into_iter()
        .chain(
            COVARIANCE
                .into_iter()
                .zip(d.covariance.into_iter().flatten()),
        )
    });
    pose.into_iter().chain(delta).find(|(_, v)| !v.is_finite())
}

/// The schema as MCAP wants it for `protobuf`: a serialized `FileDescriptorSet` holding the
/// file that defines [`ODOMETRY_SCHEMA`] (the `.proto` in the module's documentation).
pub fn schema() -> &'static [u8] {
    static SCHEMA: OnceLock<Vec<u8>> = OnceLock::new();
    SCHEMA.get_or_init(|| {
        let field = |name: &str, number: i32, ty: Type| FieldDescriptorProto {
            name: Some(name.into()),
            number: Some(number),
            label: Some(Label::Optional as i32),
            r#type: Some(ty as i32),
            ..Default::default()
        };
        let message = |name: &str, number: i32, type_name: &str| FieldDescriptorProto {
            type_name: Some(format!(".mjslam.{type_name}")),
            ..field(name, number, Type::Message)
        };
        let covariance = FieldDescriptorProto {
            label: Some(Label::Repeated as i32),
            options: Some(FieldOptions {
                packed: Some(true),
                ..Default::default()
            }),
            ..field("covariance", 6, Type::Double)
        };
        let descriptor = |name: &str, fields: Vec<FieldDescriptorProto>| DescriptorProto {
            name: Some(name.into()),
            field: fields,
            ..Default::default()
        };
        let file = FileDescriptorProto {
            name: Some("mjslam/odometry.proto".into()),
            package: Some("mjslam".into()),
            syntax: Some("proto2".into()),
            message_type: vec![
                descriptor(
                    "OdometryRecord",
                    vec![
                        field("stamp_ns", 1, Type::Uint64),
                        message("delta", 2, "OdometryDelta"),
                        message("pose", 3, "Pose2"),
                    ],
                ),
                descriptor(
                    "OdometryDelta",
                    vec![
                        field("start_ns", 1, Type::Uint64),
                        field("stamp_ns", 2, Type::Uint64),
                        field("dx", 3, Type::Double),
                        field("dy", 4, Type::Double),
                        field("dtheta", 5, Type::Double),
                        covariance,
                    ],
                ),
                descriptor(
                    "Pose2",
                    vec![
                        field("x", 1, Type::Double),
                        field("y", 2, Type::Double),
                        field("theta", 3, Type::Double),
                    ],
                ),
            ],
            ..Default::default()
        };
        FileDescriptorSet { file: vec![file] }.encode_to_vec()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(delta: bool) -> OdometryReading {
        OdometryReading {
            stamp_ns: 40_000_000,
            delta: delta.then_some(OdometryDelta {
                start_ns: 30_000_000,
                stamp_ns: 40_000_000,
                dx: 1.5339807878856412e-4,
                dy: -0.0,
                dtheta: f64::NAN,
                covariance: [
                    [1.4232760517753673e-9, 0.0, -0.0],
                    [0.0, 3.7212296550981874e-16, 4.851729153958095e-12],
                    [
                        f64::INFINITY,
                        4.851729153958095e-12,
                        f64::MIN_POSITIVE / 2.0,
                    ],
                ],
            }),
            pose: Pose2 {
                x: -1.4993097086730247,
                y: 0.0,
                theta: -0.0,
            },
        }
    }

    fn bits(r: &OdometryReading) -> Vec<u64> {
        let mut v = vec![r.stamp_ns, r.pose.x.to_bits(), r.pose.y.to_bits()];
        v.push(r.pose.theta.to_bits());
        if let Some(d) = &r.delta {
            v.extend([d.start_ns, d.stamp_ns, d.dx.to_bits(), d.dy.to_bits()]);
            v.push(d.dtheta.to_bits());
            v.extend(d.covariance.as_flattened().iter().map(|c| c.to_bits()));
        }
        v
    }

    #[test]
    fn a_record_comes_back_bit_for_bit_signed_zeros_nan_and_subnormals_included() {
        for delta in [true, false] {
            let rec = record(delta);
            let mut buf = Vec::new();
            encode(&rec, &mut buf);
            let back = decode(&buf).unwrap();
            assert_eq!(bits(&back), bits(&rec));
            assert_eq!(back.delta.is_some(), delta);
            // 15 doubles (9 bytes each with their key) and the stamps: well under JSON's ~450.
            assert!(buf.len() <= 175, "{} bytes", buf.len());
        }
    }

    /// A float's bits: any at all, or one of the values a format is likely to get wrong.
    fn word() -> impl proptest::strategy::Strategy<Value = u64> {
        use proptest::prelude::*;
        prop_oneof![
            any::<u64>(),
            Just((-0.0f64).to_bits()),
            Just(0),
            Just(f64::NAN.to_bits()),
            Just(f64::NEG_INFINITY.to_bits()),
            Just(1),
        ]
    }

    proptest::proptest! {
        /// Any record, every f64 bit pattern (NaN payloads too), comes back bit for bit; and
        /// any bytes at all decode to a record or an error, never a panic.
        #[test]
        fn any_record_round_trips_and_any_bytes_decode_or_fail(
            words in proptest::collection::vec(word(), 17),
            delta: bool,
            junk in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..256),
        ) {
            let f = |i: usize| f64::from_bits(words[i]);
            let rec = OdometryReading {
                stamp_ns: words[0],
                delta: delta.then(|| OdometryDelta {
                    start_ns: words[1],
                    stamp_ns: words[2],
                    dx: f(3),
                    dy: f(4),
                    dtheta: f(5),
                    covariance: [[f(6), f(7), f(8)], [f(9), f(10), f(11)], [f(12), f(13), f(14)]],
                }),
                pose: Pose2 { x: f(15), y: f(16), theta: f(3) },
            };
            let mut buf = Vec::new();
            encode(&rec, &mut buf);
            proptest::prop_assert_eq!(bits(&decode(&buf).unwrap()), bits(&rec));
            let _ = decode(&junk);
        }
    }

    #[test]
    fn the_first_number_that_is_not_finite_is_named() {
        let rec = record(true);
        assert_eq!(non_finite(&rec).map(|(f, _)| f), Some("delta.dtheta"));
        let mut d = rec.delta.unwrap();
        d.dtheta = 0.1;
        let rec = OdometryReading {
            delta: Some(d),
            ..rec
        };
        assert_eq!(
            non_finite(&rec),
            Some(("delta.covariance[6]", f64::INFINITY))
        );
        d.covariance[2][0] = 0.0;
        let rec = OdometryReading {
            delta: Some(d),
            ..rec
        };
        assert_eq!(non_finite(&rec), None);
        let rec = OdometryReading {
            pose: Pose2 {
                y: f64::NEG_INFINITY,
                ..rec.pose
            },
            ..rec
        };
        assert_eq!(non_finite(&rec), Some(("pose.y", f64::NEG_INFINITY)));
    }

    #[test]
    fn a_message_missing_a_field_or_with_a_short_covariance_is_refused_by_name() {
        let mut buf = Vec::new();
        OdometryMsg {
            stamp_ns: Some(1),
            delta: None,
            pose: Some(PoseMsg {
                x: Some(1.0),
                y: None,
                theta: Some(0.0),
            }),
        }
        .encode(&mut buf)
        .unwrap();
        assert_eq!(decode(&buf).unwrap_err().to_string(), "no pose.y");
        let mut rec = OdometryMsg::decode(
            &{
                let mut b = Vec::new();
                encode(&record(true), &mut b);
                b
            }[..],
        )
        .unwrap();
        rec.delta.as_mut().unwrap().covariance.pop();
        let err = decode(&rec.encode_to_vec()).unwrap_err().to_string();
        assert_eq!(
            err,
            "delta.covariance has 8 values, expected 9 (3×3, row-major)"
        );
        let err = decode(&[0xff, 0xff]).unwrap_err().to_string();
        assert!(err.starts_with("not an mjslam.OdometryRecord: "), "{err}");
    }
}
