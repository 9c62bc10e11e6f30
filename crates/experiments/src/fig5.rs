//! The demo's Fig. 5: the joint field's input (the superposed responses, Eq. 19) and the DNF
//! output (Eq. 12-14) for one reach target on a finer joint field (20 units per joint, as in
//! the paper's figure), with the kinematics skill alone and with the joint-limit skill added.
//!
//! Each 2-D view is the maximum over the two other joints (a slice through a 1-D solution
//! manifold of a 4-D field would show a dot).
//!
//! Both skills are trained here from the specs the demo uses, with the joint field refined,
//! on data babbled through the simulator on a grid of the same resolution. The kinematics
//! network of a 20^4 joint field over the whole workspace would hold about 44 million weights
//! (350 MB); only its response to one target is drawn, and that response depends only on the
//! training samples whose hand activation overlaps the target's (Eq. 6: every other sample
//! leaves the weights of the target's hand units untouched). So the network is trained on
//! those samples, with the hand field's range fixed to the full data's: its response to the
//! target is the full network's, exactly.

use crate::plot::{HeatPanel, heat_panels, project};
use anyhow::{Context, Result, bail};
use skillfield_dnf::{DnfParams, Plateau, SparseDnf, superpose};
use skillfield_population::FieldSpec;
use skillfield_skill::{Dataset, Relation, SkillSpec, Target};
use std::path::Path;

/// What the figure shows, in numbers.
#[derive(Debug, Clone)]
pub struct Fig5 {
    /// Units per joint of the joint field.
    pub units: usize,
    /// Training samples of the kinematics network (those near the target).
    pub kinematics_samples: usize,
    /// The selected posture (DNF readout, rad) without and with the joint-limit skill.
    pub selected: [Option<Vec<f64>>; 2],
}

/// A spec's fields with every dimension of `field` at `units` units, and every range that the
/// spec leaves to the data taken from `data` (so that a subset of `data` encodes the same).
fn refined(
    (file, text): (&str, &str),
    field: &str,
    units: usize,
    data: &Dataset,
) -> Result<SkillSpec> {
    let mut spec = SkillSpec::from_toml_str(text, file)?;
    for f in &mut spec.fields {
        if f.name == field {
            f.units = vec![units; f.units.len()];
        }
        if f.range.is_none() {
            let mut r = Vec::new();
            for c in &f.columns {
                let k = data.require_column(c)?;
                let (lo, hi) = data
                    .column_range(k)
                    .with_context(|| format!("no data for column `{c}`"))?;
                r.push([lo, hi]);
            }
            f.range = Some(r);
        }
    }
    spec.name = format!("{}_{units}", spec.name);
    Ok(spec)
}

/// The response of `spec` (trained on `data`; `file` names it in errors) on its motor field
/// to `given`.
fn response(
    spec: &SkillSpec,
    file: &str,
    data: &Dataset,
    given: &Target,
) -> Result<(Vec<f32>, FieldSpec)> {
    let text = toml::to_string(spec).context("writing the refined spec")?;
    let (skill, _) = skillfield_skill::train(spec, &text, file, data, &|_, _| ())?;
    let r = skill.query_targets(&[given.as_given()], &spec.motor)?;
    Ok((r, skill.motor().clone()))
}

/// Builds the figure: the two skill specs (the name their errors give, and the text), `data`
/// babbled on a grid of `units` per joint, the hand target, the
/// joint-limit skill's quality target, and the two priorities, the plateau and the DNF of the
/// system; writes the picture to `path`.
#[allow(clippy::too_many_arguments)]
pub fn build(
    kinematics_spec: (&str, &str),
    limits_spec: (&str, &str),
    data: &Dataset,
    units: usize,
    hand: [f64; 3],
    quality: &Target,
    priorities: (f32, f32),
    plateau: &Plateau,
    dnf_params: &DnfParams,
    path: &Path,
) -> Result<Fig5> {
    let kspec = refined(kinematics_spec, "joints", units, data)?;
    let lspec = refined(limits_spec, "joints", units, data)?;
    // The samples whose hand activation can overlap the target's: within the encoding radius
    // of the target on every hand axis (Eq. 1-2: beyond it the activation is below cut-off).
    let hand_decl = kspec
        .fields
        .iter()
        .find(|f| f.name == "hand")
        .context("the kinematics spec has a `hand` field")?;
    let hand_field = &kspec.field_specs(data, kinematics_spec.0)?
        [kspec.field_index("hand").context("hand field")?];
    let cols: Vec<usize> = hand_decl
        .columns
        .iter()
        .map(|c| data.require_column(c))
        .collect::<Result<_, _>>()?;
    let reach: Vec<f64> = hand_field
        .dims()
        .iter()
        .map(|d| (hand_field.radius() + 1.0) * d.spacing())
        .collect();
    let mut near = Dataset::new(data.columns().to_vec(), "babbled grid near the target");
    for i in 0..data.rows() {
        let row = data.row(i);
        if (0..3).all(|k| (row[cols[k]] - hand[k]).abs() <= reach[k]) {
            near.push_row(row);
        }
    }
    if near.rows() == 0 {
        bail!("no babbled posture puts the hand near the Fig. 5 target {hand:?}");
    }
    let target = Target {
        field: "hand".into(),
        values: hand.to_vec(),
        relation: Relation::Equal,
    };
    let (rk, joints) = response(&kspec, kinematics_spec.0, &near, &target)?;
    let (rl, joints_l) = response(&lspec, limits_spec.0, data, quality)?;
    if joints.stable_hash() != joints_l.stable_hash() {
        bail!("the two refined skills have different joint fields");
    }
    let shape = joints.shape();
    let mut panels = Vec::new();
    let mut selected = [None, None];
    for (row, responses) in [
        vec![(priorities.0, rk.as_slice())],
        vec![(priorities.0, rk.as_slice()), (priorities.1, rl.as_slice())],
    ]
    .into_iter()
    .enumerate()
    {
        let mut input = vec![0f32; joints.units()];
        superpose(&responses, plateau, &mut input)?;
        // The field the arbiter runs: Eq. 12-14 on the input's support above the input
        // threshold (crates/dnf/src/sparse.rs).
        let mut dnf = SparseDnf::new(&shape, *dnf_params, dnf_params.input_threshold())?;
        dnf.set_input_dense(&input)?;
        dnf.run_until_settled(3000, 1e-5);
        let mut out = vec![0f32; joints.units()];
        dnf.output_into(&mut out)?;
        let q = dnf.readout_grid().map(|g| joints.grid_to_value(&g));
        let label = if row == 0 {
            "kinematics alone"
        } else {
            "kinematics + joint limits"
        };
        for (a, b) in [(0usize, 1usize), (2, 3)] {
            for (what, values) in [("input", &input), ("DNF output", &out)] {
                panels.push(HeatPanel {
                    title: format!("{label}: {what}"),
                    x: joints.dims()[a].clone(),
                    y: joints.dims()[b].clone(),
                    x_label: format!("{} (rad)", joints.dims()[a].name),
                    y_label: format!("{} (rad)", joints.dims()[b].name),
                    cells: project(&joints, values, a, b),
                    max: 1.0,
                });
            }
        }
        selected[row] = q;
    }
    heat_panels(
        &panels,
        4,
        &format!(
            "Fig. 5: joint field ({units}^4) for one reach target: input (Eq. 19) and DNF output, each as two 2-D views (maximum over the other two joints)"
        ),
        path,
    )?;
    Ok(Fig5 {
        units,
        kinematics_samples: near.rows(),
        selected,
    })
}
