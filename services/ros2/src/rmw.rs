//! rmw_zenoh's wire format as ROS 2 **Jazzy** has it (rmw_zenoh_cpp 0.2, its
//! `docs/design.md`): the data key expressions, the type hashes, the attachment every
//! message carries, and the liveliness tokens by which ROS 2 discovers nodes, publishers and
//! subscriptions. Other distributions differ (Humble's rmw_zenoh used another attachment):
//! this module is Jazzy's only. The tests check it against zenoh-ros2-sdk 0.1.8 and
//! eclipse-zenoh 1.10.2 (tests/data/golden.json).

/// A ROS 2 message type: its names and its type hash.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypeInfo {
    /// The ROS name, `pkg/msg/Type`.
    pub ros: &'static str,
    /// The DDS name in keys and tokens, `pkg::msg::dds_::Type_`.
    pub dds: &'static str,
    /// The RIHS01 type hash (Jazzy's message definitions), as `rosbags` 0.11.9 computes it
    /// (`get_typestore(Stores.ROS2_JAZZY).hash_rihs01(name)`).
    pub hash: &'static str,
}

/// `sensor_msgs/msg/JointState`.
pub const JOINT_STATE: TypeInfo = TypeInfo {
    ros: "sensor_msgs/msg/JointState",
    dds: "sensor_msgs::msg::dds_::JointState_",
    hash: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
};

/// `std_msgs/msg/String`.
pub const STRING: TypeInfo = TypeInfo {
    ros: "std_msgs/msg/String",
    dds: "std_msgs::msg::dds_::String_",
    hash: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
};

/// `geometry_msgs/msg/PointStamped`.
pub const POINT_STAMPED: TypeInfo = TypeInfo {
    ros: "geometry_msgs/msg/PointStamped",
    dds: "geometry_msgs::msg::dds_::PointStamped_",
    hash: "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
};

/// `std_msgs/msg/Float64MultiArray`.
pub const FLOAT64_MULTI_ARRAY: TypeInfo = TypeInfo {
    ros: "std_msgs/msg/Float64MultiArray",
    dds: "std_msgs::msg::dds_::Float64MultiArray_",
    hash: "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
};

/// The types the adapter knows.
pub const TYPES: [&TypeInfo; 4] = [&JOINT_STATE, &STRING, &POINT_STAMPED, &FLOAT64_MULTI_ARRAY];

/// The prefix of every liveliness token.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// The default QoS (reliable, volatile, keep last 10, no deadline, lifespan or liveliness
/// lease) as a token encodes it: fields equal to the default are left empty.
pub const QOS_DEFAULT: &str = "::,10:,:,:,,";

/// A name in a token: `/` becomes `%`; the root namespace (or none) is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() || name == "/" {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// A topic's fully qualified name: an absolute `topic` as it is, a relative one under the
/// node's namespace `ns` (`/` or `/a/b`).
pub fn qualify(ns: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else {
        format!("{}/{topic}", ns.trim_end_matches('/'))
    }
}

/// The data key of topic `fqn` (fully qualified) of type `t` in ROS domain `domain`:
/// `<domain>/<topic without its leading />/<dds type>/<hash>`.
pub fn topic_key(domain: u32, fqn: &str, t: &TypeInfo) -> String {
    format!(
        "{domain}/{}/{}/{}",
        fqn.trim_start_matches('/'),
        t.dds,
        t.hash
    )
}

/// The node, as its tokens name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Node {
    /// The ROS domain.
    pub domain: u32,
    /// The zenoh session's id (its hex form).
    pub zid: String,
    /// The node's id within the session.
    pub id: u32,
    /// Its namespace (`/` or `/a/b`).
    pub namespace: String,
    /// Its name.
    pub name: String,
}

/// What an endpoint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl EntityKind {
    /// Its code in a token.
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
        }
    }
}

impl Node {
    /// The node's liveliness token:
    /// `@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave %>/<namespace>/<name>`.
    pub fn token(&self) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/NN/%/{}/{}",
            self.domain,
            self.zid,
            self.id,
            self.id,
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    /// A publisher's or subscription's token: the node's fields, the entity id and kind, then
    /// `<topic mangled>/<dds type>/<hash>/<qos>`.
    pub fn endpoint_token(&self, entity: u32, kind: EntityKind, fqn: &str, t: &TypeInfo) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity}/{}/%/{}/{}/{}/{}/{}/{QOS_DEFAULT}",
            self.domain,
            self.zid,
            self.id,
            kind.code(),
            mangle(&self.namespace),
            mangle(&self.name),
            mangle(fqn),
            t.dds,
            t.hash
        )
    }
}

/// A publisher or subscription another node declared (read from its token).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// Its zenoh session.
    pub zid: String,
    /// `MP`, `MS` or another code.
    pub kind: String,
    /// The node's namespace and name, `/ns/name`.
    pub node: String,
    /// The topic's fully qualified name.
    pub topic: String,
    /// Its DDS type name.
    pub dds: String,
    /// Its type hash.
    pub hash: String,
}

/// A token's name back: `%` is `/`.
fn demangle(s: &str) -> String {
    s.replace('%', "/")
}

/// Reads an endpoint's token (`None` for a node's token or anything else).
pub fn parse_endpoint_token(key: &str) -> Option<Endpoint> {
    let p: Vec<&str> = key.split('/').collect();
    if p.len() != 13 || p[0] != ADMIN_SPACE {
        return None;
    }
    let ns = demangle(p[7]);
    let node = if ns == "/" {
        format!("/{}", demangle(p[8]))
    } else {
        format!("{ns}/{}", demangle(p[8]))
    };
    Some(Endpoint {
        zid: p[2].to_string(),
        kind: p[5].to_string(),
        node,
        topic: demangle(p[9]),
        dds: p[10].to_string(),
        hash: p[11].to_string(),
    })
}

/// The attachment of every message rmw_zenoh (Jazzy) publishes: zenoh-ext's serialisation of
/// `(i64 sequence number, i64 source timestamp (ns), [u8; 16] publisher gid)`: two
/// little-endian `i64`, the gid's length as one LEB128 byte (16) and its bytes; 33 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's sequence number.
    pub seq: i64,
    /// The source timestamp (ns since the epoch).
    pub timestamp_ns: i64,
    /// The publisher's gid.
    pub gid: [u8; 16],
}

/// Why an attachment could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// Not 33 bytes, or the gid's length is not 16.
    #[error(
        "an attachment of {len} bytes (gid length byte {gid_len:?}): Jazzy's is 33 bytes with a 16-byte gid"
    )]
    Malformed {
        /// Its length.
        len: usize,
        /// Its gid length byte, if it has one.
        gid_len: Option<u8>,
    },
}

impl Attachment {
    /// Its 33 bytes.
    pub fn encode(&self) -> [u8; 33] {
        let mut b = [0u8; 33];
        b[..8].copy_from_slice(&self.seq.to_le_bytes());
        b[8..16].copy_from_slice(&self.timestamp_ns.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.gid);
        b
    }

    /// Reads one.
    pub fn decode(b: &[u8]) -> Result<Self, AttachmentError> {
        if b.len() != 33 || b[16] != 16 {
            return Err(AttachmentError::Malformed {
                len: b.len(),
                gid_len: b.get(16).copied(),
            });
        }
        let i64_at = |k: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b[k..k + 8]);
            i64::from_le_bytes(a)
        };
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..]);
        Ok(Self {
            seq: i64_at(0),
            timestamp_ns: i64_at(8),
            gid,
        })
    }
}

/// A gid as hex (how the log lines name a publisher).
pub fn gid_hex(gid: &[u8; 16]) -> String {
    gid.iter().map(|b| format!("{b:02x}")).collect()
}

/// The gid of entity `entity` of the session with id bytes `zid`: the session's 16 bytes
/// with the entity id folded into the last four, unique per entity of a session.
pub fn gid_of(zid: &[u8; 16], entity: u32) -> [u8; 16] {
    let mut g = *zid;
    for (k, b) in entity.to_be_bytes().iter().enumerate() {
        g[12 + k] ^= b;
    }
    // Keep it apart from the session id itself (entity 0).
    g[0] ^= 0x5f;
    g
}
