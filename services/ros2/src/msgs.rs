//! The ROS 2 messages the adapter sends and reads, with their CDR encoding: exactly
//! `sensor_msgs/msg/JointState`, `std_msgs/msg/String`, `geometry_msgs/msg/PointStamped` and
//! `std_msgs/msg/Float64MultiArray` (with `std_msgs/msg/Header`, `builtin_interfaces/msg/Time`
//! and the multi-array layout inside), as ROS 2 Jazzy defines them. The tests check the bytes
//! against `rosbags` 0.11.9 (tests/data/golden.json).

use crate::cdr::{CdrError, Reader, Writer};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds after the epoch (negative before it).
    pub fn as_ns(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// In which frame.
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut Writer) {
        w.i32(self.stamp.sec);
        w.u32(self.stamp.nanosec);
        w.string(&self.frame_id);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time {
                sec: r.i32("header.stamp.sec")?,
                nanosec: r.u32("header.stamp.nanosec")?,
            },
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// A message with a CDR encoding.
pub trait Message: Sized {
    /// Its ROS 2 type ([`crate::rmw::TypeInfo`]).
    const TYPE: &'static crate::rmw::TypeInfo;
    /// Writes its fields.
    fn write(&self, w: &mut Writer);
    /// Reads its fields.
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError>;

    /// Its CDR bytes (with the header).
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        self.write(&mut w);
        w.finish()
    }

    /// Reads one message from CDR bytes; nothing but padding may follow it.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(bytes)?;
        let m = Self::read(&mut r)?;
        r.finish()?;
        Ok(m)
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad).
    pub position: Vec<f64>,
    /// Velocities (rad/s); empty if not known.
    pub velocity: Vec<f64>,
    /// Efforts; empty if not known.
    pub effort: Vec<f64>,
}

impl Message for JointState {
    const TYPE: &'static crate::rmw::TypeInfo = &crate::rmw::JOINT_STATE;
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        w.strings(&self.name);
        w.f64s(&self.position);
        w.f64s(&self.velocity);
        w.f64s(&self.effort);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            name: r.strings("name")?,
            position: r.f64s("position")?,
            velocity: r.f64s("velocity")?,
            effort: r.f64s("effort")?,
        })
    }
}

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl Message for StringMsg {
    const TYPE: &'static crate::rmw::TypeInfo = &crate::rmw::STRING;
    fn write(&self, w: &mut Writer) {
        w.string(&self.data);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            data: r.string("data")?,
        })
    }
}

/// `geometry_msgs/msg/PointStamped`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The point (m).
    pub point: [f64; 3],
}

impl Message for PointStamped {
    const TYPE: &'static crate::rmw::TypeInfo = &crate::rmw::POINT_STAMPED;
    fn write(&self, w: &mut Writer) {
        self.header.write(w);
        for &v in &self.point {
            w.f64(v);
        }
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        Ok(Self {
            header,
            point: [r.f64("point.x")?, r.f64("point.y")?, r.f64("point.z")?],
        })
    }
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Dimension {
    /// Its label.
    pub label: String,
    /// Its size.
    pub size: u32,
    /// Its stride.
    pub stride: u32,
}

/// `std_msgs/msg/Float64MultiArray` (ros2_control's forward command controllers take it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Float64MultiArray {
    /// `layout.dim`.
    pub dims: Vec<Dimension>,
    /// `layout.data_offset`.
    pub data_offset: u32,
    /// The values.
    pub data: Vec<f64>,
}

impl Message for Float64MultiArray {
    const TYPE: &'static crate::rmw::TypeInfo = &crate::rmw::FLOAT64_MULTI_ARRAY;
    fn write(&self, w: &mut Writer) {
        w.u32(self.dims.len() as u32);
        for d in &self.dims {
            w.string(&d.label);
            w.u32(d.size);
            w.u32(d.stride);
        }
        w.u32(self.data_offset);
        w.f64s(&self.data);
    }
    fn read(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        let n = r.u32("layout.dim")? as usize;
        // Each dimension takes at least 13 bytes: a corrupt count is refused on the way.
        let mut dims = Vec::with_capacity(n.min(64));
        for _ in 0..n {
            dims.push(Dimension {
                label: r.string("layout.dim.label")?,
                size: r.u32("layout.dim.size")?,
                stride: r.u32("layout.dim.stride")?,
            });
        }
        Ok(Self {
            dims,
            data_offset: r.u32("layout.data_offset")?,
            data: r.f64s("data")?,
        })
    }
}
