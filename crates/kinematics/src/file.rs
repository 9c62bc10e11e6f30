//! Robot files (TOML): `convention = "standard-dh"` or `convention = "urdf"`.

use crate::{Joint, JointModel, Robot, RobotError};
use nalgebra::Matrix4;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DhFile {
    name: String,
    #[allow(dead_code)]
    convention: String,
    /// Row-major 4x4 base transform; identity if absent.
    base: Option<[[f64; 4]; 4]>,
    #[serde(rename = "link")]
    links: Vec<DhLink>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DhLink {
    name: String,
    a: f64,
    d: f64,
    alpha: f64,
    offset: f64,
    min: f64,
    max: f64,
    /// Present: the joint is not learned and held at this value.
    fixed: Option<f64>,
    /// The learned range `[lo, hi]` inside `[min, max]` (default: the limits).
    range: Option<[f64; 2]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UrdfFile {
    name: String,
    #[allow(dead_code)]
    convention: String,
    /// Path of the URDF, relative to the robot file.
    urdf: String,
    root: String,
    tip: String,
    learned: Vec<LearnedJoint>,
    /// Values of the other movable joints, by URDF joint name (default 0).
    #[serde(default)]
    hold: BTreeMap<String, f64>,
    /// The tool point `[x, y, z]` in the tip link's frame (m): the hand is there.
    tool: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LearnedJoint {
    /// URDF joint name.
    joint: String,
    /// Name to use (default: the URDF joint name).
    name: Option<String>,
    /// The learned range `[lo, hi]` inside the URDF limits (default: the limits).
    range: Option<[f64; 2]>,
}

pub(crate) fn load(path: &Path) -> Result<Robot, RobotError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RobotError::Read {
        file: file.clone(),
        source,
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse(&text, &file, dir)
}

pub(crate) fn parse(text: &str, file: &str, dir: &Path) -> Result<Robot, RobotError> {
    let parse_err = |e: toml::de::Error| RobotError::Parse {
        file: file.to_string(),
        message: e.to_string(),
    };
    let table: toml::Table = toml::from_str(text).map_err(parse_err)?;
    let convention = table
        .get("convention")
        .and_then(|v| v.as_str())
        .ok_or_else(|| RobotError::Invalid {
            file: file.to_string(),
            what: "missing `convention` (\"standard-dh\" or \"urdf\")".into(),
        })?;
    match convention {
        "standard-dh" => {
            let f: DhFile = toml::from_str(text).map_err(parse_err)?;
            let base = f.base.map_or_else(Matrix4::identity, |rows| {
                Matrix4::from_fn(|r, c| rows[r][c])
            });
            let joints = f
                .links
                .into_iter()
                .map(|l| Joint {
                    name: l.name,
                    model: JointModel::Dh {
                        a: l.a,
                        d: l.d,
                        alpha: l.alpha,
                        offset: l.offset,
                    },
                    min: l.min,
                    max: l.max,
                    hold: l.fixed,
                    range: l.range.map(|[lo, hi]| (lo, hi)),
                })
                .collect();
            Robot::new(f.name, base, joints).map_err(|e| rename(e, file))
        }
        "urdf" => {
            let f: UrdfFile = toml::from_str(text).map_err(parse_err)?;
            let urdf_path = dir.join(&f.urdf);
            let urdf_file = urdf_path.display().to_string();
            let urdf_text =
                std::fs::read_to_string(&urdf_path).map_err(|source| RobotError::Read {
                    file: urdf_file.clone(),
                    source,
                })?;
            let arm = crate::UrdfArm {
                name: f.name,
                root: f.root,
                tip: f.tip,
                learned: f
                    .learned
                    .into_iter()
                    .map(|l| crate::LearnedJoint {
                        name: l.name.unwrap_or_else(|| l.joint.clone()),
                        joint: l.joint,
                        range: l.range.map(|[lo, hi]| (lo, hi)),
                    })
                    .collect(),
                hold: f.hold,
                tool: f.tool,
            };
            Robot::from_urdf_str(&arm, &urdf_text, &urdf_file)
        }
        other => Err(RobotError::Invalid {
            file: file.to_string(),
            what: format!("unknown convention `{other}`; expected \"standard-dh\" or \"urdf\""),
        }),
    }
}

/// Errors from [`Robot::new`] name the robot; from a file they should name the file.
fn rename(e: RobotError, file: &str) -> RobotError {
    match e {
        RobotError::Invalid { what, .. } => RobotError::Invalid {
            file: file.to_string(),
            what,
        },
        other => other,
    }
}
