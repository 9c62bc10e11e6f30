//! Parameters of the field dynamics.

use crate::DnfError;

/// Parameters of the dynamic neural field (Eq. 12-14) plus the model details the paper leaves
/// open.
///
/// [`Default`] is the paper's literal model (Sec. IV-A: `tau` 15, `h` -0.1, `w_e` 1.26, `w_i`
/// 0.004, `sigma_e` 0.6, un-normalised kernel, unit input gain). Taken literally it does **not**
/// select one solution (see the crate documentation for measurements); use
/// [`DnfParams::selective`] for the tuned preset that does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DnfParams {
    /// Time constant `tau` of Eq. 12, in steps (> 0). Each step moves `u` by `1 / tau` of the way
    /// to its momentary fixed point. Values below 1 overshoot.
    pub tau: f32,
    /// Resting level `h` of Eq. 12 (the paper's "global self-inhibition"). Without input and
    /// without active units every unit relaxes to `h`.
    pub h: f32,
    /// Strength `w_E` of the Gaussian excitation of Eq. 14 (>= 0). With
    /// [`normalize_kernel`](Self::normalize_kernel) it is the total excitation a fully active
    /// neighbourhood gives a unit; without, it is the self-excitation of a unit (the kernel's
    /// centre weight).
    pub w_e: f32,
    /// Global inhibition `w_I` of Eq. 14 (>= 0): every active unit inhibits every unit, itself
    /// included, by `w_i * f(u_j)`.
    pub w_i: f32,
    /// Width `sigma_E` of the excitatory Gaussian of Eq. 14, in grid units (> 0).
    pub sigma_e: f32,
    /// The Gaussian is truncated at `ceil(kernel_radius_sigmas * sigma_e)` grid units along every
    /// dimension (a box truncation, which the separable convolution implies). The paper does
    /// not truncate; 3 sigmas drops weights below 1.2 % of the centre for the default
    /// `sigma_e` (the next tap would be 4e-6). Must be > 0.
    pub kernel_radius_sigmas: f32,
    /// If true the 1-D Gaussian is divided by its (truncated) sum, so the N-D kernel sums to 1
    /// in the interior of the field and `w_e` is the total excitation. The paper does not
    /// normalise (false).
    pub normalize_kernel: bool,
    /// Gain applied to the input `S_i` of Eq. 12 before it enters the dynamics (finite). The
    /// paper uses the input as is (1).
    pub input_gain: f32,
    /// If true the global inhibition `-w_i * sum_j f(u_j)` is integrated implicitly (backward
    /// Euler in that one term: it uses the output *after* the step), all other terms explicitly.
    /// The fixed points are those of Eq. 12, but the step is stable for any `w_i * units /
    /// tau`: with the explicit Euler step of the paper (false), a strong inhibition over a large
    /// active plateau (`w_i * n / tau > 2`) overshoots and the field flickers between all-on and
    /// all-off. Solved exactly per step (a monotone scalar equation), O(active units).
    pub implicit_inhibition: bool,
    /// A unit counts as active when its output `f(u)` (Eq. 13) exceeds this threshold (>= 0,
    /// < 1). [`crate::Dnf::is_at_rest`] is true when no unit is active: then no motor command
    /// should be issued.
    pub rest_threshold: f32,
}

impl Default for DnfParams {
    /// The paper's literal values (Sec. IV-A) with no extra model details.
    fn default() -> Self {
        Self {
            tau: 15.0,
            h: -0.1,
            w_e: 1.26,
            w_i: 0.004,
            sigma_e: 0.6,
            kernel_radius_sigmas: 3.0,
            normalize_kernel: false,
            input_gain: 1.0,
            implicit_inhibition: false,
            rest_threshold: 0.0,
        }
    }
}

impl DnfParams {
    /// The paper's literal parameters; the same as [`Default`].
    #[must_use]
    pub fn paper() -> Self {
        Self::default()
    }

    /// The tuned preset that selects one localized peak (crate docs: "Tuned preset").
    ///
    /// | field | paper | here | why |
    /// |---|---|---|---|
    /// | `tau` | 15 | 15 | kept |
    /// | `sigma_e` | 0.6 | 0.6 | kept: a narrow kernel keeps most excitation on thin manifolds |
    /// | `normalize_kernel` | no | yes | `w_e` becomes the total excitation, independent of the grid dimension |
    /// | `w_e` | 1.26 | 5.0 | local gain `w_e * (kernel mass on a curve, about 0.3 in 4-D)` must exceed 1 so that a uniform plateau breaks up into one peak |
    /// | `w_i` | 0.004 | 1.5 | one peak must push every other plateau unit below threshold: two peaks cannot coexist |
    /// | `implicit_inhibition` | no | yes | `w_i * n / tau` is far above 2 for plateaus of hundreds of units; the explicit step would flicker |
    /// | `h` | -0.1 | -3.0 | no self-sustained peaks: a peak dies within about 10 steps once its input is gone |
    /// | `input_gain` | 1 | 10 | input plateaus in `[0, 1]` must overcome `h`: the input threshold is `-h / gain = 0.3` |
    ///
    /// Consequence: plateaus below 0.3 alone never form a peak (they only help at
    /// intersections). Measured behaviour is in the crate's tests.
    #[must_use]
    pub fn selective() -> Self {
        Self {
            tau: 15.0,
            h: -3.0,
            w_e: 5.0,
            w_i: 1.5,
            sigma_e: 0.6,
            kernel_radius_sigmas: 3.0,
            normalize_kernel: true,
            input_gain: 10.0,
            implicit_inhibition: true,
            rest_threshold: 0.0,
        }
    }

    /// The smallest input level that drives a unit above threshold on its own,
    /// `-h / input_gain` (infinite if the gain is not positive).
    #[must_use]
    pub fn input_threshold(&self) -> f32 {
        if self.input_gain > 0.0 {
            -self.h / self.input_gain
        } else {
            f32::INFINITY
        }
    }

    /// Radius of the truncated kernel in grid units: `ceil(kernel_radius_sigmas * sigma_e)`.
    #[must_use]
    pub fn kernel_radius(&self) -> usize {
        let r = (self.kernel_radius_sigmas * self.sigma_e).ceil();
        if r.is_finite() && r > 0.0 {
            // Truncation is intended: r is a small positive integer-valued float.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let r = r as usize;
            r
        } else {
            0
        }
    }

    /// Checks every field; returns the first violation as [`DnfError::InvalidParameter`].
    ///
    /// # Errors
    /// `InvalidParameter` naming the field if `tau <= 0`, `sigma_e <= 0`,
    /// `kernel_radius_sigmas <= 0`, `w_e < 0`, `w_i < 0`, `rest_threshold` outside `[0, 1)`, or
    /// any value is NaN or infinite.
    pub fn validate(&self) -> Result<(), DnfError> {
        fn check(
            name: &'static str,
            value: f32,
            ok: bool,
            reason: &'static str,
        ) -> Result<(), DnfError> {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(DnfError::InvalidParameter {
                    name,
                    value,
                    reason,
                })
            }
        }
        check("tau", self.tau, self.tau > 0.0, "must be finite and > 0")?;
        check("h", self.h, true, "must be finite")?;
        check("w_e", self.w_e, self.w_e >= 0.0, "must be finite and >= 0")?;
        check("w_i", self.w_i, self.w_i >= 0.0, "must be finite and >= 0")?;
        check(
            "sigma_e",
            self.sigma_e,
            self.sigma_e > 0.0,
            "must be finite and > 0",
        )?;
        check(
            "kernel_radius_sigmas",
            self.kernel_radius_sigmas,
            self.kernel_radius_sigmas > 0.0,
            "must be finite and > 0",
        )?;
        check("input_gain", self.input_gain, true, "must be finite")?;
        check(
            "rest_threshold",
            self.rest_threshold,
            (0.0..1.0).contains(&self.rest_threshold),
            "must be in [0, 1)",
        )?;
        Ok(())
    }

    /// The 1-D kernel taps `g[k] = exp(-k^2 / (2 sigma_e^2))`, `k = 0..=radius`, divided by the
    /// sum over `-radius..=radius` if [`normalize_kernel`](Self::normalize_kernel) is set. The
    /// N-D weight of Eq. 14 between units `i` and `j` is `w_e * prod_d g[|i_d - j_d|] - w_i`
    /// (the Gaussian of the Euclidean distance factorises over dimensions).
    #[must_use]
    pub fn kernel_taps(&self) -> Vec<f32> {
        let r = self.kernel_radius();
        let two_s2 = 2.0 * f64::from(self.sigma_e) * f64::from(self.sigma_e);
        let taps: Vec<f64> = (0..=r)
            .map(|k| {
                #[allow(clippy::cast_precision_loss)]
                let k = k as f64;
                (-k * k / two_s2).exp()
            })
            .collect();
        let norm = if self.normalize_kernel {
            taps[0] + 2.0 * taps[1..].iter().sum::<f64>()
        } else {
            1.0
        };
        #[allow(clippy::cast_possible_truncation)]
        taps.iter().map(|&t| (t / norm) as f32).collect()
    }
}
