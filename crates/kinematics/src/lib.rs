//! Serial kinematic chains: the robot's true kinematics.
//!
//! In skillfield only the simulator (and the dataset tools that play the robot) use this
//! crate: skills and the arbiter learn from samples and never call the forward kinematics.
//!
//! A [`Robot`] is a base transform followed by a chain of joints. Joints are described either
//! in standard Denavit-Hartenberg form (`A = Rz(q + offset) Tz(d) Tx(a) Rx(alpha)`, iKin's
//! convention) or as URDF joints (`A = origin * Rot(axis, q)`). Some joints are *learned* (the
//! ones a skill controls, in chain order); the others are held at fixed values. The hand is the
//! origin of the last frame.
//!
//! Robot files are TOML (see `config/robots/`): `convention = "standard-dh"` with a table of
//! `[[link]]`s, or `convention = "urdf"` naming a URDF file, a root and a tip link, and the
//! learned joints.
//!
//! For evaluations only, [`best_margin`] is an oracle: the best joint-limit margin of any
//! posture that reaches a hand target, by constrained optimisation on these kinematics.
//!
//! ```no_run
//! let arm = skillfield_kinematics::Robot::load("config/robots/icub_right_arm.toml")?;
//! let hand = arm.hand_position(&[0.0, 0.0, 0.0, 1.5795])?;
//! println!("{} joints {:?}: hand at {hand:?}", arm.name(), arm.joint_names());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod file;
mod oracle;
mod urdf;

pub use error::{PostureError, RobotError};
pub use oracle::{BestPosture, OracleOptions, best_margin, reach_from};
pub use urdf::{LearnedJoint, UrdfArm, UrdfJoint, UrdfJointKind, urdf_chain};

use nalgebra::{Matrix4, Rotation3, Unit, Vector3};
use std::path::Path;

/// How one joint moves its frame.
#[derive(Debug, Clone, PartialEq)]
pub enum JointModel {
    /// Standard DH: `A = Rz(q + offset) * Tz(d) * Tx(a) * Rx(alpha)`.
    Dh {
        /// Link length along the new x axis (m).
        a: f64,
        /// Offset along the previous z axis (m).
        d: f64,
        /// Twist about the new x axis (rad).
        alpha: f64,
        /// Added to the joint value (rad).
        offset: f64,
    },
    /// URDF revolute or continuous joint: `A = origin * Rot(axis, q)`.
    Revolute {
        /// The joint's origin in its parent frame.
        origin: Matrix4<f64>,
        /// Rotation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
    /// URDF fixed joint: `A = origin`; it has no joint value.
    Fixed {
        /// The joint's origin in its parent frame.
        origin: Matrix4<f64>,
    },
}

/// One joint of a chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name (for a learned joint, the name datasets and skills use).
    pub name: String,
    /// Geometry.
    pub model: JointModel,
    /// Lower limit (rad).
    pub min: f64,
    /// Upper limit (rad).
    pub max: f64,
    /// `Some(v)`: not learned, held at `v`. `None`: learned.
    pub hold: Option<f64>,
    /// The learned range `(lo, hi)` inside the limits: what babbling samples and the motor
    /// field covers; `None`: the limits. The limits stay what the simulator enforces.
    pub range: Option<(f64, f64)>,
}

impl Joint {
    /// True for a joint that skills control.
    pub fn is_learned(&self) -> bool {
        self.hold.is_none() && !matches!(self.model, JointModel::Fixed { .. })
    }

    /// The joint's transform at value `q`.
    pub fn transform(&self, q: f64) -> Matrix4<f64> {
        match &self.model {
            JointModel::Dh {
                a,
                d,
                alpha,
                offset,
            } => {
                let (st, ct) = (q + offset).sin_cos();
                let (sa, ca) = alpha.sin_cos();
                Matrix4::new(
                    ct,
                    -st * ca,
                    st * sa,
                    a * ct,
                    st,
                    ct * ca,
                    -ct * sa,
                    a * st,
                    0.0,
                    sa,
                    ca,
                    *d,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                )
            }
            JointModel::Revolute { origin, axis } => {
                origin * Rotation3::from_axis_angle(axis, q).to_homogeneous()
            }
            JointModel::Fixed { origin } => *origin,
        }
    }
}

/// A serial chain with a base transform: the robot's true kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    name: String,
    base: Matrix4<f64>,
    joints: Vec<Joint>,
    learned: Vec<usize>,
}

impl Robot {
    /// Builds a robot; checks names and limits.
    pub fn new(
        name: impl Into<String>,
        base: Matrix4<f64>,
        joints: Vec<Joint>,
    ) -> Result<Self, RobotError> {
        let name = name.into();
        let invalid = |what: String| RobotError::Invalid {
            file: name.clone(),
            what,
        };
        for (k, j) in joints.iter().enumerate() {
            if joints[..k].iter().any(|o| o.name == j.name) {
                return Err(invalid(format!("two joints are named `{}`", j.name)));
            }
            if j.is_learned() && !(j.min.is_finite() && j.max.is_finite() && j.min < j.max) {
                return Err(invalid(format!(
                    "joint `{}`: limits [{}, {}] must be finite with min < max",
                    j.name, j.min, j.max
                )));
            }
            if let Some((lo, hi)) = j.range
                && !(lo.is_finite() && hi.is_finite() && lo < hi && lo >= j.min && hi <= j.max)
            {
                return Err(invalid(format!(
                    "joint `{}`: learned range [{lo}, {hi}] must have lo < hi inside the \
                     limits [{}, {}]",
                    j.name, j.min, j.max
                )));
            }
        }
        let learned: Vec<usize> = (0..joints.len())
            .filter(|&k| joints[k].is_learned())
            .collect();
        if learned.is_empty() {
            return Err(invalid("no learned joint".into()));
        }
        Ok(Self {
            name,
            base,
            joints,
            learned,
        })
    }

    /// Loads a robot file (TOML, `standard-dh` or `urdf` convention; module docs).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, RobotError> {
        file::load(path.as_ref())
    }

    /// Parses a `standard-dh` or `urdf` robot description; `origin` names it in errors, and
    /// a URDF path inside is relative to `dir`.
    pub fn from_toml_str(text: &str, origin: &str, dir: &Path) -> Result<Self, RobotError> {
        file::parse(text, origin, dir)
    }

    /// Builds a robot from URDF text (`origin` names it in errors): the chain of `arm` from
    /// its root link to its tip link, its learned joints (in chain order, each once) with
    /// their learned ranges, every other movable joint held at its value in `arm.hold` (by
    /// URDF joint name) or 0, and the hand at `arm.tool` in the tip frame. A closed loop, a
    /// prismatic, planar or floating joint on the chain, and learned joints out of chain
    /// order are refused, naming the joint.
    pub fn from_urdf_str(arm: &UrdfArm, urdf_text: &str, origin: &str) -> Result<Self, RobotError> {
        urdf::chain(arm, urdf_text, origin)
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// All joints of the chain, learned and held, in order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// Names of the learned joints, in chain order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.learned
            .iter()
            .map(|&k| self.joints[k].name.as_str())
            .collect()
    }
    /// Number of learned joints.
    pub fn dof(&self) -> usize {
        self.learned.len()
    }
    /// Limits `(min, max)` of the learned joints: what the simulator enforces.
    pub fn limits(&self) -> Vec<(f64, f64)> {
        self.learned
            .iter()
            .map(|&k| (self.joints[k].min, self.joints[k].max))
            .collect()
    }
    /// Learned ranges `(lo, hi)` of the learned joints (inside the limits; the limits where a
    /// robot file gives none): what babbling samples and the motor field covers.
    pub fn ranges(&self) -> Vec<(f64, f64)> {
        self.learned
            .iter()
            .map(|&k| {
                let j = &self.joints[k];
                j.range.unwrap_or((j.min, j.max))
            })
            .collect()
    }

    fn check(&self, q: &[f64]) -> Result<(), PostureError> {
        if q.len() != self.dof() {
            return Err(PostureError::WrongLength {
                expected: self.dof(),
                got: q.len(),
            });
        }
        for (v, &k) in q.iter().zip(&self.learned) {
            if !v.is_finite() {
                return Err(PostureError::NotFinite {
                    joint: self.joints[k].name.clone(),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    /// Frames of the chain for learned joint values `q`: the base, then the frame after every
    /// joint (the last one is the hand frame). No clamping: `q` is used as given.
    pub fn frames(&self, q: &[f64]) -> Result<Vec<Matrix4<f64>>, PostureError> {
        let mut out = Vec::with_capacity(self.joints.len() + 1);
        out.push(self.base);
        self.chain(q, |t| out.push(*t))?;
        Ok(out)
    }

    /// Walks the chain for learned joint values `q` (held joints at their values, fixed ones
    /// at 0), calling `visit` with the transform after each joint; returns the last one.
    fn chain(
        &self,
        q: &[f64],
        mut visit: impl FnMut(&Matrix4<f64>),
    ) -> Result<Matrix4<f64>, PostureError> {
        self.check(q)?;
        let mut t = self.base;
        let mut next = q.iter();
        for j in &self.joints {
            let v = match (&j.model, j.hold) {
                (JointModel::Fixed { .. }, _) => 0.0,
                (_, Some(h)) => h,
                (_, None) => *next.next().expect("checked length"),
            };
            t *= j.transform(v);
            visit(&t);
        }
        Ok(t)
    }

    /// Origins of [`Robot::frames`]: the points to draw the links through.
    pub fn frame_origins(&self, q: &[f64]) -> Result<Vec<[f64; 3]>, PostureError> {
        Ok(self
            .frames(q)?
            .iter()
            .map(|m| [m[(0, 3)], m[(1, 3)], m[(2, 3)]])
            .collect())
    }

    /// Hand position (the origin of the last frame) for learned joint values `q`, in metres,
    /// in the base's root frame. No clamping.
    pub fn hand_position(&self, q: &[f64]) -> Result<[f64; 3], PostureError> {
        let t = self.chain(q, |_| ())?;
        Ok([t[(0, 3)], t[(1, 3)], t[(2, 3)]])
    }

    /// `q` clamped into the joint limits.
    pub fn clamp(&self, q: &[f64]) -> Vec<f64> {
        q.iter()
            .zip(self.limits())
            .map(|(v, (lo, hi))| v.clamp(lo, hi))
            .collect()
    }

    /// The posture-quality sensor of the paper's Exp. 2: 1 in the middle of every joint range,
    /// 0 when any joint is at a limit, smooth in between (a "modified cosine"):
    ///
    /// ```text
    /// quality(q) = min over learned joints of (1 - cos(2 pi (q - lo) / (hi - lo))) / 2
    /// ```
    ///
    /// Values outside the limits count as at the limit (0).
    pub fn quality(&self, q: &[f64]) -> Result<f64, PostureError> {
        self.check(q)?;
        Ok(q.iter()
            .zip(self.limits())
            .map(|(v, (lo, hi))| {
                let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
                (1.0 - (2.0 * std::f64::consts::PI * t).cos()) / 2.0
            })
            .fold(1.0, f64::min))
    }

    /// The joint-limit margin of a posture (the distance to the joint limits that Exp. 2
    /// reports): the minimum over learned joints of the distance to the nearer limit as a
    /// fraction of the range, 0 at (or beyond) a limit, 0.5 in the middle.
    pub fn limit_margin(&self, q: &[f64]) -> Result<f64, PostureError> {
        self.check(q)?;
        Ok(q.iter()
            .zip(self.limits())
            .map(|(v, (lo, hi))| ((v - lo).min(hi - v) / (hi - lo)).max(0.0))
            .fold(f64::INFINITY, f64::min))
    }
}
