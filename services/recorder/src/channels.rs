//! The channels [`crate::record`] and [`crate::view`] write: the raw bus messages and the
//! viewer channels derived from them (decoded here, never sent back).
//!
//! | channel | type | rate |
//! |---|---|---|
//! | `/bus/<service>` | the bus message's bytes ([`crate::RAW_ENCODING`]) | every message |
//! | `/arm/frames` | `foxglove.FrameTransforms` (a frame per link) | <= 50 Hz |
//! | `/arm/scene` | `foxglove.SceneUpdate` (links, hand, target, selected posture as a ghost arm) | <= 50 Hz |
//! | `/arm/joints` | JSON: joints by name, hand, moving, quality | <= 100 Hz |
//! | `/arm/command` | JSON: the command's joints by name | <= 100 Hz |
//! | `/arm/hand_error` | JSON: distance of the hand to the position target (mm) | <= 100 Hz |
//! | `/dnf/input`, `/dnf/output` | `foxglove.RawImage` (max projections, as Fig. 5) | <= 20 Hz |
//! | `/skills/<name>/response` | `foxglove.RawImage` | <= 20 Hz |
//! | `/skills` | JSON: the skill table | <= 10 Hz |
//! | `/status` | JSON: tick rate, state age, solution, commands | <= 10 Hz |
//! | `/system` | JSON: the launcher's processes, pids, restarts | on each message |

use crate::image;
use crate::{RAW_ENCODING, RAW_PREFIX, RAW_SCHEMA_ENCODING};
use foxglove::messages::{
    Color, FrameTransform, FrameTransforms, LinePrimitive, Pose, Quaternion, RawImage, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use nalgebra::{Matrix4, Rotation3, UnitQuaternion};
use serde::Serialize;
use skillfield_bus::field::{FieldCopy, dense_into};
use skillfield_bus::raw::{Layout, RawMessage, layout, slice_parts};
use skillfield_bus::topics::{self, TopicDecl};
use skillfield_bus::view::{LauncherView, StatusView};
use skillfield_bus::{
    Command, DnfInputHeader, ResponseHeader, SelectionHeader, State, Status, SystemInfo, TaskTable,
    name_str,
};
use skillfield_bus::{Content, Unit};
use skillfield_kinematics::Robot;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Nanoseconds between two messages of a channel at most `hz` per second.
const fn period(hz: u64) -> u64 {
    1_000_000_000 / hz
}
const ARM_PERIOD: u64 = period(50);
const PLOT_PERIOD: u64 = period(100);
const IMAGE_PERIOD: u64 = period(20);
const TABLE_PERIOD: u64 = period(10);

/// The JSON description of a bus type's byte layout (the raw channels' schema data).
pub fn raw_schema(t: &TopicDecl) -> Option<Schema> {
    let l = layout(t)?;
    let doc = match l {
        Layout::Fixed(bytes) => serde_json::json!({
            "type": t.type_name, "layout": "fixed", "bytes": bytes,
            "byte_order": "little", "defined_in": "skillfield-bus, crates/bus/src/messages.rs",
        }),
        Layout::Slice(header) => serde_json::json!({
            "type": t.type_name, "layout": "slice", "header_bytes": header,
            "element": {"bytes": 8, "fields": [["index", "u32"], ["value", "f32"]]},
            "element_meaning": "the field's non-zero units, ascending; none when the header's content is not carried (unchanged)",
            "byte_order": "little", "defined_in": "skillfield-bus, crates/bus/src/messages.rs",
        }),
    };
    Some(Schema::new(
        t.type_name,
        RAW_SCHEMA_ENCODING,
        serde_json::to_vec(&doc).ok()?,
    ))
}

/// A throttled channel: logs at most once per `period` ns of log time.
struct Every<C> {
    channel: C,
    period: u64,
    last: Option<u64>,
}

impl<C> Every<C> {
    fn new(channel: C, period: u64) -> Self {
        Self {
            channel,
            period,
            last: None,
        }
    }
    /// Whether a message at `t` is due (and counts it as sent): `period` after the last one,
    /// less a tenth, so that a source at the channel's rate (the 20 Hz DNF input, jittering by
    /// a millisecond) passes every message.
    fn due(&mut self, t: u64) -> bool {
        let due = self
            .last
            .is_none_or(|l| t < l || t.saturating_sub(l) >= self.period - self.period / 10);
        if due {
            self.last = Some(t);
        }
        due
    }
}

/// A JSON channel with its JSON schema.
fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &str,
) -> Arc<RawChannel> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            schema_name,
            "jsonschema",
            schema.as_bytes().to_vec(),
        ))
        .build_raw()
        .expect("a json channel with a schema is valid")
}

fn log_json(ch: &RawChannel, value: &impl Serialize, t: u64) {
    if let Ok(bytes) = serde_json::to_vec(value) {
        ch.log_with_meta(&bytes, PartialMetadata::with_log_time(t));
    }
}

const JOINTS_SCHEMA: &str = r#"{"type":"object","title":"skillfield.Joints","properties":{"seq":{"type":"integer"},"joints":{"type":"object","additionalProperties":{"type":"number"},"description":"learned joints (rad) by name"},"hand":{"type":"array","items":{"type":"number"},"description":"hand position (m)"},"moving":{"type":"boolean"},"quality":{"type":"number"}},"required":["seq","joints"]}"#;
const ERROR_SCHEMA: &str = r#"{"type":"object","title":"skillfield.HandError","properties":{"error_mm":{"type":"number"},"target":{"type":"array","items":{"type":"number"}},"field":{"type":"string"}},"required":["error_mm","target"]}"#;
const SKILLS_SCHEMA: &str = r#"{"type":"object","title":"skillfield.Skills","description":"the skill table as `skill list --json` prints it","properties":{"skills":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"host":{"type":"string"},"state":{"type":"string"},"priority":{"type":"number"},"rate_hz":{"type":"number"},"age_ms":{"type":["number","null"]},"task_error":{"type":"number"},"field_hash":{"type":"string"}}}}},"required":["skills"]}"#;
const STATUS_SCHEMA: &str = r#"{"type":"object","title":"skillfield.Status","description":"the arbiter as `status --json` prints it","properties":{"rate_hz":{"type":"number","description":"arbiter ticks per second"},"field_hash":{"type":"string"},"solution":{"type":"boolean"},"commands":{"type":"integer"},"regime":{"type":"string"}},"required":["rate_hz"]}"#;
const SYSTEM_SCHEMA: &str = r#"{"type":"object","title":"skillfield.System","description":"the launcher as `status --json` prints it","properties":{"system":{"type":"string"},"pid":{"type":"integer"},"processes":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"kind":{"type":"string"},"state":{"type":"string"},"pid":{"type":["integer","null"]},"restarts":{"type":"integer"}}}}},"required":["processes"]}"#;

#[derive(Serialize)]
struct JointsJson<'a> {
    seq: u64,
    joints: BTreeMap<&'a str, f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hand: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    moving: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    quality: Option<f64>,
}

/// The arm: the robot and the last values needed to draw it.
struct Arm {
    robot: Robot,
    /// Frame names: the base, then one per joint of the chain.
    frames: Vec<String>,
    names: Vec<String>,
    target: Option<([f64; 3], String)>,
    selected: Option<Vec<f64>>,
    frames_out: Every<Channel<FrameTransforms>>,
    scene_out: Every<Channel<SceneUpdate>>,
}

impl Arm {
    /// The links' frames as transforms, each relative to its parent.
    fn log_frames(&self, frames: &[Matrix4<f64>], t_ns: u64) {
        let mut out = FrameTransforms::default();
        for (k, m) in frames.iter().enumerate() {
            let (parent, rel) = if k == 0 {
                ("world".to_string(), *m)
            } else {
                let inv = frames[k - 1]
                    .try_inverse()
                    .unwrap_or_else(Matrix4::identity);
                (self.frames[k - 1].clone(), inv * m)
            };
            out.transforms
                .push(frame(&parent, &self.frames[k], &rel, t_ns));
        }
        self.frames_out
            .channel
            .log_with_meta(&out, PartialMetadata::with_log_time(t_ns));
    }

    /// The 3-D scene: the arm, the hand, the target and the selection's ghost.
    fn log_scene(&self, frames: &[Matrix4<f64>], hand: [f64; 3], t_ns: u64) {
        let mut entities = vec![arm_entity(
            "arm",
            frames,
            colour(0.85, 0.85, 0.9, 1.0),
            t_ns,
        )];
        entities.push(sphere("hand", hand, 0.02, colour(0.2, 0.6, 1.0, 1.0), t_ns));
        if let Some((target, _)) = &self.target {
            entities.push(sphere(
                "target",
                *target,
                0.02,
                colour(1.0, 0.3, 0.2, 1.0),
                t_ns,
            ));
        }
        if let Some(sel) = &self.selected
            && let Ok(ghost) = self.robot.frames(sel)
        {
            entities.push(arm_entity(
                "selection",
                &ghost,
                colour(0.3, 1.0, 0.4, 0.35),
                t_ns,
            ));
        }
        let mut update = SceneUpdate {
            entities,
            ..Default::default()
        };
        if self.selected.is_none() {
            update
                .deletions
                .push(foxglove::messages::SceneEntityDeletion {
                    timestamp: Some(stamp(t_ns)),
                    r#type: 0,
                    id: "selection".into(),
                });
        }
        self.scene_out
            .channel
            .log_with_meta(&update, PartialMetadata::with_log_time(t_ns));
    }
}

/// The channels of one recording or view, and what is needed to derive the viewer's.
pub struct Channels {
    ctx: Arc<Context>,
    namespace: String,
    /// Each bus service's raw channel and the messages logged on it.
    raw: BTreeMap<String, (Arc<RawChannel>, u64)>,
    arm: Option<Arm>,
    joints: Every<Arc<RawChannel>>,
    command: Every<Arc<RawChannel>>,
    hand_error: Every<Arc<RawChannel>>,
    skills: Every<Arc<RawChannel>>,
    status: Every<Arc<RawChannel>>,
    system: Arc<RawChannel>,
    input: Every<Channel<RawImage>>,
    output: Every<Channel<RawImage>>,
    responses: BTreeMap<String, Every<Channel<RawImage>>>,
    /// The motor field's shape, from the arbiter's DNF input header.
    shape: Option<Vec<usize>>,
    /// The last hand position (from the state).
    hand: Option<[f64; 3]>,
    /// Each slice service's field as last carried (it travels only when it changes).
    fields: BTreeMap<String, FieldCopy>,
}

/// Parses a log time into a protobuf timestamp.
fn stamp(t: u64) -> Timestamp {
    Timestamp::new((t / 1_000_000_000) as u32, (t % 1_000_000_000) as u32)
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

impl Channels {
    /// The channels of namespace `namespace` on `ctx`; with `robot`, the arm's too.
    pub fn new(ctx: &Arc<Context>, namespace: &str, robot: Option<Robot>) -> Self {
        let arm = robot.map(|robot| {
            let mut frames = vec!["base".to_string()];
            frames.extend(robot.joints().iter().map(|j| j.name.clone()));
            Arm {
                names: robot.joint_names().iter().map(|s| s.to_string()).collect(),
                frames,
                robot,
                target: None,
                selected: None,
                frames_out: Every::new(ctx.channel_builder("/arm/frames").build(), ARM_PERIOD),
                scene_out: Every::new(ctx.channel_builder("/arm/scene").build(), ARM_PERIOD),
            }
        });
        Self {
            raw: BTreeMap::new(),
            arm,
            joints: Every::new(
                json_channel(ctx, "/arm/joints", "skillfield.Joints", JOINTS_SCHEMA),
                PLOT_PERIOD,
            ),
            command: Every::new(
                json_channel(ctx, "/arm/command", "skillfield.Joints", JOINTS_SCHEMA),
                PLOT_PERIOD,
            ),
            hand_error: Every::new(
                json_channel(ctx, "/arm/hand_error", "skillfield.HandError", ERROR_SCHEMA),
                PLOT_PERIOD,
            ),
            skills: Every::new(
                json_channel(ctx, "/skills", "skillfield.Skills", SKILLS_SCHEMA),
                TABLE_PERIOD,
            ),
            status: Every::new(
                json_channel(ctx, "/status", "skillfield.Status", STATUS_SCHEMA),
                TABLE_PERIOD,
            ),
            system: json_channel(ctx, "/system", "skillfield.System", SYSTEM_SCHEMA),
            input: Every::new(ctx.channel_builder("/dnf/input").build(), IMAGE_PERIOD),
            output: Every::new(ctx.channel_builder("/dnf/output").build(), IMAGE_PERIOD),
            responses: BTreeMap::new(),
            shape: None,
            hand: None,
            fields: BTreeMap::new(),
            namespace: namespace.to_string(),
            ctx: ctx.clone(),
        }
    }

    /// Messages logged so far per raw bus service.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.raw.iter().map(|(s, (_, n))| (s.clone(), *n)).collect()
    }

    /// Logs one bus message of `service` (topic `t`) at log time `t_ns`, raw and into the
    /// viewer channels it feeds.
    pub fn on_message(&mut self, t: &'static TopicDecl, service: &str, m: &RawMessage, t_ns: u64) {
        // A service's channel and count are made once; later messages allocate nothing here.
        if !self.raw.contains_key(service) {
            let mut b = self
                .ctx
                .channel_builder(format!("{RAW_PREFIX}{service}"))
                .message_encoding(RAW_ENCODING)
                .add_metadata("service", service);
            if let Some(s) = raw_schema(t) {
                b = b.schema(s);
            }
            let ch = b.build_raw().expect("a raw channel with a schema is valid");
            self.raw.insert(service.to_string(), (ch, 0));
        }
        if let Some((ch, n)) = self.raw.get_mut(service) {
            ch.log_with_meta(&m.bytes, PartialMetadata::with_log_time(t_ns));
            *n += 1;
        }
        self.derive(t, service, &m.bytes, t_ns);
    }

    fn derive(&mut self, t: &'static TopicDecl, service: &str, bytes: &[u8], t_ns: u64) {
        match t.pattern {
            p if p == topics::STATE.pattern => {
                if let Some(s) = read::<State>(bytes) {
                    self.on_state(&s, t_ns);
                }
            }
            p if p == topics::COMMAND.pattern => {
                if let Some(c) = read::<Command>(bytes)
                    && self.command.due(t_ns)
                {
                    let dof = (c.dof as usize).min(c.joints.len());
                    let msg = JointsJson {
                        seq: c.seq,
                        joints: self.named(&c.joints[..dof]),
                        hand: None,
                        moving: None,
                        quality: None,
                    };
                    log_json(&self.command.channel, &msg, t_ns);
                }
            }
            p if p == topics::TASK_TABLE.pattern => {
                if let Some(tt) = read::<TaskTable>(bytes)
                    && let Some(arm) = &mut self.arm
                {
                    // The position target: the first 3-value task at a value.
                    arm.target = tt.tasks[..(tt.count as usize).min(tt.tasks.len())]
                        .iter()
                        .find(|k| {
                            k.len == 3
                                && !k.clear.get()
                                && k.relation.get() == Some(skillfield_bus::Relation::Equal)
                        })
                        .map(|k| ([k.values[0], k.values[1], k.values[2]], name_str(&k.field)));
                }
            }
            p if p == topics::STATUS.pattern => {
                if let Some(st) = read::<Status>(bytes) {
                    self.on_status(&st, t_ns);
                }
            }
            p if p == topics::SYSTEM.pattern => {
                if let Some(si) = read::<SystemInfo>(bytes) {
                    log_json(&self.system, &LauncherView::new(&si), t_ns);
                }
            }
            p if p == topics::DNF_INPUT.pattern => {
                if let Some((h, payload)) = slice_parts::<DnfInputHeader>(bytes) {
                    let n = (h.ndim as usize).min(h.shape.len());
                    self.shape = Some(h.shape[..n].iter().map(|&u| u as usize).collect());
                    if let Some(units) = self.take_field(service, &h.content, &payload)
                        && self.input.due(t_ns)
                    {
                        let v = self.dense_field(service, units);
                        self.log_image(Which::Input, &v, t_ns);
                    }
                }
            }
            p if p == topics::SELECTION.pattern => {
                if let Some((h, payload)) = slice_parts::<SelectionHeader>(bytes) {
                    if let Some(arm) = &mut self.arm {
                        let dof = (h.dof as usize).min(h.posture.len());
                        arm.selected = h.has_peak.get().then(|| h.posture[..dof].to_vec());
                    }
                    if let Some(units) = self.take_field(service, &h.content, &payload)
                        && self.output.due(t_ns)
                    {
                        let v = self.dense_field(service, units);
                        self.log_image(Which::Output, &v, t_ns);
                    }
                }
            }
            p if p == topics::RESPONSE.pattern => {
                let Some((h, payload)) = slice_parts::<ResponseHeader>(bytes) else {
                    return;
                };
                let skill = topics::RESPONSE
                    .instance_of(service)
                    .flatten()
                    .unwrap_or_default();
                let ctx = self.ctx.clone();
                let ch = self.responses.entry(skill.clone()).or_insert_with(|| {
                    Every::new(
                        ctx.channel_builder(format!("/skills/{skill}/response"))
                            .build(),
                        IMAGE_PERIOD,
                    )
                });
                let due = ch.due(t_ns);
                if let Some(units) = self.take_field(service, &h.content, &payload)
                    && due
                {
                    let v = self.dense_field(service, units);
                    self.log_image(Which::Response(skill), &v, t_ns);
                }
            }
            _ => {}
        }
    }

    /// Takes a slice sample of `service` (its content and payload) into its field's copy;
    /// the field's units if this reader holds the content the sample names (a reader that
    /// joined late waits for it to travel again: at most a second). Malformed units are
    /// dropped.
    fn take_field(&mut self, service: &str, content: &Content, payload: &[Unit]) -> Option<usize> {
        if !self.fields.contains_key(service) {
            self.fields.insert(service.to_string(), FieldCopy::new());
        }
        let copy = self.fields.get_mut(service)?;
        copy.apply(content, payload).ok()?;
        copy.units().map(|_| content.units as usize)
    }

    /// The field of `service` as last taken, dense (`units` values).
    fn dense_field(&self, service: &str, units: usize) -> Vec<f32> {
        let mut dense = vec![0.0; units];
        if let Some(u) = self.fields.get(service).and_then(FieldCopy::units) {
            dense_into(u, &mut dense);
        }
        dense
    }

    fn named(&self, q: &[f64]) -> BTreeMap<&str, f64> {
        let names = self.arm.as_ref().map(|a| a.names.as_slice()).unwrap_or(&[]);
        q.iter()
            .enumerate()
            .map(|(k, &v)| {
                (
                    names.get(k).map_or(JOINT_INDEX[k.min(7)], |s| s.as_str()),
                    v,
                )
            })
            .collect()
    }

    fn on_state(&mut self, s: &State, t_ns: u64) {
        let dof = (s.dof as usize).min(s.joints.len());
        let q = &s.joints[..dof];
        self.hand = Some(s.hand);
        if self.joints.due(t_ns) {
            let msg = JointsJson {
                seq: s.seq,
                joints: self.named(q),
                hand: Some(s.hand),
                moving: Some(s.moving.get()),
                quality: Some(s.quality),
            };
            log_json(&self.joints.channel, &msg, t_ns);
        }
        let Some(arm) = &mut self.arm else { return };
        if let Some((target, field)) = &arm.target
            && self.hand_error.due(t_ns)
        {
            let d = (0..3)
                .map(|k| (s.hand[k] - target[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            log_json(
                &self.hand_error.channel,
                &serde_json::json!({"error_mm": d * 1e3, "target": target, "field": field}),
                t_ns,
            );
        }
        let frames_due = arm.frames_out.due(t_ns);
        let scene_due = arm.scene_out.due(t_ns);
        if !(frames_due || scene_due) {
            return;
        }
        let Ok(frames) = arm.robot.frames(q) else {
            return;
        };
        if frames_due {
            arm.log_frames(&frames, t_ns);
        }
        if scene_due {
            arm.log_scene(&frames, s.hand, t_ns);
        }
    }

    /// The status and the skill table, as `status --json` and `skill list --json` print
    /// them ([`skillfield_bus::view`]).
    fn on_status(&mut self, st: &Status, t_ns: u64) {
        let (status_due, skills_due) = (self.status.due(t_ns), self.skills.due(t_ns));
        if !(status_due || skills_due) {
            return;
        }
        let v = StatusView::new(&self.namespace, st, None);
        if status_due {
            log_json(&self.status.channel, &v.arbiter, t_ns);
        }
        if skills_due {
            log_json(
                &self.skills.channel,
                &serde_json::json!({ "skills": v.skills }),
                t_ns,
            );
        }
    }

    fn log_image(&mut self, which: Which, act: &[f32], t_ns: u64) {
        let Some(shape) = &self.shape else { return };
        let Some(p) = image::picture(shape, act) else {
            return;
        };
        let frame_id = match &which {
            Which::Input => "dnf_input".to_string(),
            Which::Output => "dnf_output".to_string(),
            Which::Response(s) => format!("{s}_response"),
        };
        let msg = RawImage {
            timestamp: Some(stamp(t_ns)),
            frame_id,
            width: p.width,
            height: p.height,
            encoding: "rgb8".into(),
            step: p.width * 3,
            data: p.data.into(),
        };
        let meta = PartialMetadata::with_log_time(t_ns);
        match which {
            Which::Input => self.input.channel.log_with_meta(&msg, meta),
            Which::Output => self.output.channel.log_with_meta(&msg, meta),
            Which::Response(s) => {
                if let Some(ch) = self.responses.get(&s) {
                    ch.channel.log_with_meta(&msg, meta);
                }
            }
        }
    }
}

/// Names for joints when no robot is known.
const JOINT_INDEX: [&str; 8] = ["q0", "q1", "q2", "q3", "q4", "q5", "q6", "q7"];

enum Which {
    Input,
    Output,
    Response(String),
}

fn read<T: bytemuck::Pod>(bytes: &[u8]) -> Option<T> {
    (bytes.len() == size_of::<T>()).then(|| bytemuck::pod_read_unaligned(bytes))
}

fn frame(parent: &str, child: &str, m: &Matrix4<f64>, t_ns: u64) -> FrameTransform {
    let r = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    let q = UnitQuaternion::from_rotation_matrix(&r);
    FrameTransform {
        timestamp: Some(stamp(t_ns)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(v3(m[(0, 3)], m[(1, 3)], m[(2, 3)])),
        rotation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

fn identity_pose() -> Pose {
    Pose {
        position: Some(v3(0.0, 0.0, 0.0)),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

/// The links as a line strip through the frame origins, in the world frame.
fn arm_entity(id: &str, frames: &[Matrix4<f64>], c: Color, t_ns: u64) -> SceneEntity {
    let points = frames
        .iter()
        .map(|m| foxglove::messages::Point3 {
            x: m[(0, 3)],
            y: m[(1, 3)],
            z: m[(2, 3)],
        })
        .collect();
    SceneEntity {
        timestamp: Some(stamp(t_ns)),
        frame_id: "world".into(),
        id: id.into(),
        lines: vec![LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(identity_pose()),
            thickness: 0.015,
            scale_invariant: false,
            points,
            color: Some(c),
            ..Default::default()
        }],
        ..Default::default()
    }
}

fn sphere(id: &str, at: [f64; 3], d: f64, c: Color, t_ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(t_ns)),
        frame_id: "world".into(),
        id: id.into(),
        spheres: vec![SpherePrimitive {
            pose: Some(Pose {
                position: Some(v3(at[0], at[1], at[2])),
                ..identity_pose()
            }),
            size: Some(v3(d, d, d)),
            color: Some(c),
        }],
        ..Default::default()
    }
}
