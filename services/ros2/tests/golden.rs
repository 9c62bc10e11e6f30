//! The adapter's CDR, type hashes, keys, tokens and attachments against golden data made by
//! code not written here: `rosbags` 0.11.9, zenoh-ros2-sdk 0.1.8 and eclipse-zenoh 1.10.2
//! (tests/data/make_golden.py says how; the data is tests/data/golden.json).
#![allow(clippy::unwrap_used)] // test helpers may unwrap: a panic is a test failure

use serde_json::Value;
use skillfield_ros2::cdr::CdrError;
use skillfield_ros2::msgs::{
    Dimension, Float64MultiArray, Header, JointState, Message, PointStamped, StringMsg, Time,
};
use skillfield_ros2::rmw::{self, Attachment, EntityKind, Node};

fn golden() -> Value {
    serde_json::from_str(include_str!("data/golden.json")).expect("golden.json parses")
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap().to_string())
        .collect()
}

fn header(f: &Value) -> Header {
    Header {
        stamp: Time {
            sec: f["sec"].as_i64().unwrap() as i32,
            nanosec: f["nanosec"].as_u64().unwrap() as u32,
        },
        frame_id: f["frame_id"].as_str().unwrap().into(),
    }
}

/// Encodes `m` and compares with the golden bytes, then decodes the golden bytes back.
fn check<M: Message + PartialEq + std::fmt::Debug>(case: &Value, m: M) {
    let want = hex(case["cdr"].as_str().unwrap());
    let name = case["name"].as_str().unwrap();
    assert_eq!(case["type"].as_str().unwrap(), M::TYPE.ros, "{name}");
    assert_eq!(hex_of(&m.encode()), hex_of(&want), "{name}: encoded bytes");
    assert_eq!(M::decode(&want).unwrap(), m, "{name}: decoded");
}

fn hex_of(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn cdr_bytes_match_rosbags_both_ways() {
    let g = golden();
    let cases = g["cdr"].as_array().unwrap();
    assert_eq!(cases.len(), 9);
    for c in cases {
        let f = &c["fields"];
        match c["type"].as_str().unwrap() {
            "sensor_msgs/msg/JointState" => check(
                c,
                JointState {
                    header: header(f),
                    name: strings(&f["name"]),
                    position: f64s(&f["position"]),
                    velocity: f64s(&f["velocity"]),
                    effort: f64s(&f["effort"]),
                },
            ),
            "std_msgs/msg/String" => check(
                c,
                StringMsg {
                    data: f["data"].as_str().unwrap().into(),
                },
            ),
            "geometry_msgs/msg/PointStamped" => check(
                c,
                PointStamped {
                    header: header(f),
                    point: [
                        f["x"].as_f64().unwrap(),
                        f["y"].as_f64().unwrap(),
                        f["z"].as_f64().unwrap(),
                    ],
                },
            ),
            "std_msgs/msg/Float64MultiArray" => check(
                c,
                Float64MultiArray {
                    dims: f["dims"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|d| Dimension {
                            label: d["label"].as_str().unwrap().into(),
                            size: d["size"].as_u64().unwrap() as u32,
                            stride: d["stride"].as_u64().unwrap() as u32,
                        })
                        .collect(),
                    data_offset: f["data_offset"].as_u64().unwrap() as u32,
                    data: f64s(&f["data"]),
                },
            ),
            t => panic!("a golden case of type {t}"),
        }
    }
}

#[test]
fn type_hashes_are_rosbags_jazzy_hashes() {
    let g = golden();
    assert_eq!(g["distribution"], "jazzy");
    let h = g["hashes"].as_object().unwrap();
    assert_eq!(h.len(), rmw::TYPES.len());
    for t in rmw::TYPES {
        assert_eq!(h[t.ros].as_str().unwrap(), t.hash, "{}", t.ros);
    }
}

#[test]
fn keys_and_tokens_are_the_sdks() {
    let g = golden();
    let k = &g["keys"];
    assert_eq!(k["qos_default"].as_str().unwrap(), rmw::QOS_DEFAULT);
    let type_of = |name: &str| *rmw::TYPES.iter().find(|t| t.ros == name).unwrap();
    for d in k["data"].as_array().unwrap() {
        let t = type_of(d["type"].as_str().unwrap());
        let key = rmw::topic_key(
            d["domain"].as_u64().unwrap() as u32,
            d["topic"].as_str().unwrap(),
            t,
        );
        assert_eq!(key, d["key"].as_str().unwrap());
    }
    let node = |n: &Value| Node {
        domain: n["domain"].as_u64().unwrap() as u32,
        zid: n["zid"].as_str().unwrap().into(),
        id: n["node_id"].as_u64().unwrap() as u32,
        namespace: n["namespace"].as_str().unwrap().into(),
        name: n["name"].as_str().unwrap().into(),
    };
    for n in k["node"].as_array().unwrap() {
        assert_eq!(node(n).token(), n["key"].as_str().unwrap());
    }
    for e in k["endpoint"].as_array().unwrap() {
        let kind = match e["kind"].as_str().unwrap() {
            "MP" => EntityKind::Publisher,
            _ => EntityKind::Subscription,
        };
        let t = type_of(e["type"].as_str().unwrap());
        let topic = e["topic"].as_str().unwrap();
        let token = node(e).endpoint_token(e["entity_id"].as_u64().unwrap() as u32, kind, topic, t);
        assert_eq!(token, e["key"].as_str().unwrap());
        // And read back.
        let p = rmw::parse_endpoint_token(&token).unwrap();
        assert_eq!((p.topic.as_str(), p.kind.as_str()), (topic, kind.code()));
        assert_eq!((p.dds.as_str(), p.hash.as_str()), (t.dds, t.hash));
        let ns = e["namespace"].as_str().unwrap();
        let name = e["name"].as_str().unwrap();
        assert_eq!(p.node, format!("{}/{name}", ns.trim_end_matches('/')));
    }
}

#[test]
fn attachments_are_zenoh_ext_serialisations() {
    let g = golden();
    for a in g["attachments"].as_array().unwrap() {
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&hex(a["gid"].as_str().unwrap()));
        let att = Attachment {
            seq: a["seq"].as_i64().unwrap(),
            timestamp_ns: a["ts"].as_i64().unwrap(),
            gid,
        };
        let want = hex(a["bytes"].as_str().unwrap());
        assert_eq!(att.encode().to_vec(), want);
        assert_eq!(Attachment::decode(&want).unwrap(), att);
    }
    assert!(Attachment::decode(&[0u8; 32]).is_err());
    let mut wrong_len = Attachment {
        seq: 1,
        timestamp_ns: 2,
        gid: [3; 16],
    }
    .encode();
    wrong_len[16] = 8;
    assert!(Attachment::decode(&wrong_len).is_err());
}

#[test]
fn malformed_cdr_is_refused_naming_the_field() {
    let g = golden();
    let js = hex(g["cdr"][0]["cdr"].as_str().unwrap());
    // Every truncation fails, and none panics.
    for n in 0..js.len() - 3 {
        assert!(JointState::decode(&js[..n]).is_err(), "a cut at {n} bytes");
    }
    // A big-endian header.
    let mut be = js.clone();
    be[1] = 0;
    assert_eq!(
        JointState::decode(&be).unwrap_err(),
        CdrError::Encapsulation([0, 0])
    );
    // A name count far larger than the message: refused before anything is allocated.
    let mut huge = js.clone();
    let at = 4 + 4 + 4 + 8; // header, stamp, frame_id "" (length, NUL, padding)
    huge[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = JointState::decode(&huge).unwrap_err().to_string();
    assert!(e.contains("`name`"), "{e}");
    // Bytes after the message.
    let mut long = js.clone();
    long.extend_from_slice(&[0; 8]);
    assert_eq!(
        JointState::decode(&long).unwrap_err(),
        CdrError::Trailing(8)
    );
    // A string without its NUL.
    let s = hex(g["cdr"][2]["cdr"].as_str().unwrap());
    let mut no_nul = s.clone();
    *no_nul.last_mut().unwrap() = b'x';
    let e = StringMsg::decode(&no_nul).unwrap_err().to_string();
    assert!(e.contains("`data`") && e.contains("NUL"), "{e}");
    // A NUL inside the text (its first byte, after the header and the length).
    let text = StringMsg::decode(&s).unwrap().data;
    assert!(text.len() >= 2, "the golden string {text:?}");
    let mut inner_nul = s.clone();
    inner_nul[8] = 0;
    let e = StringMsg::decode(&inner_nul).unwrap_err().to_string();
    assert!(
        e.contains("`data`") && e.contains("a NUL before its end"),
        "{e}"
    );
    // Padding after the message: zero bytes are taken, any other refused.
    let mut padded = s.clone();
    padded.extend_from_slice(&[0, 0]);
    assert_eq!(StringMsg::decode(&padded).unwrap().data, text);
    *padded.last_mut().unwrap() = 7;
    assert_eq!(
        StringMsg::decode(&padded).unwrap_err(),
        CdrError::Padding(vec![0, 7])
    );
}
