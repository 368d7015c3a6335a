//! Flow-matching samplers for rectified flow with velocity prediction.
//!
//! Training pairs data `x0` with noise `e ~ N(0, I)` along
//! `x_t = (1 - t) x0 + t e` and regresses the velocity `v = e - x0`.
//! Sampling integrates `dx/dt = v(x, t)` from `t = 1` (the noise, passed in
//! by the caller) to `t = 0` (the sample) on the uniform grid
//! `t_i = 1 - i / steps` ([`timestep`]).
//!
//! The velocity comes from a [`VelocityField`] (the neural network in
//! `nexus-engine`); its errors pass through unchanged in
//! [`FlowSampleError::Field`]. Analog-bit encoding of occupancy lives in
//! [`crate::octree`], its readback in [`crate::occupancy`].
//!
//! Untrusted input: the noise and every velocity are checked for NaN and
//! infinity, so a diverging network gives an `Err`, not a garbage sample.
//! Scratch memory is a few copies of `x`.

use alloc::vec::Vec;
use core::fmt;

/// A velocity field `v(x, t)` over a flat state (for example `[N, 8]` child
/// bits or `[V, L]` latents, row-major).
pub trait VelocityField {
    /// What a failed evaluation returns; [`sample_flow`] passes it through.
    type Error;

    /// Writes `v(x, t)` into `out` (`out.len() == x.len()`).
    fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), Self::Error>;
}

/// The ODE integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampler {
    /// First order, one velocity evaluation per step.
    #[default]
    Euler,
    /// Second order (explicit trapezoid), two evaluations per step; the last
    /// step evaluates the field at `t = 0` too.
    Heun,
    /// Second-order multistep, one evaluation per step: Adams-Bashforth 2 on
    /// the velocity, the first step Euler. For rectified flow the
    /// first-order DPM-Solver++ update is exactly the Euler step, and this is
    /// its two-step (2M-style) extension, reusing the previous velocity.
    DpmSolver2,
}

impl Sampler {
    /// Velocity evaluations that `steps` steps cost.
    pub fn evaluations(self, steps: usize) -> usize {
        match self {
            Sampler::Euler | Sampler::DpmSolver2 => steps,
            Sampler::Heun => steps.saturating_mul(2),
        }
    }
}

/// Settings of [`sample_flow`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlowOptions {
    /// Integration steps from `t = 1` to `t = 0` (the paper: 20 per level).
    pub steps: usize,
    /// The integrator (default [`Sampler::Euler`]).
    pub sampler: Sampler,
}

/// The most integration steps a sampler runs: 50x the paper's 20, so that a
/// mistyped count is an error, not a run without end.
pub const MAX_STEPS: usize = 1000;

impl FlowOptions {
    /// At least one step and at most [`MAX_STEPS`].
    pub fn check(&self) -> Result<(), FlowError> {
        match self.steps {
            0 => Err(FlowError::ZeroSteps),
            steps if steps > MAX_STEPS => Err(FlowError::TooManySteps {
                steps,
                max: MAX_STEPS,
            }),
            _ => Ok(()),
        }
    }
}

impl Default for FlowOptions {
    fn default() -> Self {
        FlowOptions {
            steps: 20,
            sampler: Sampler::Euler,
        }
    }
}

/// Errors of the samplers themselves.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum FlowError {
    /// `FlowOptions::steps` is zero.
    ZeroSteps,
    /// `FlowOptions::steps` is above [`MAX_STEPS`].
    TooManySteps {
        /// The steps asked for.
        steps: usize,
        /// [`MAX_STEPS`].
        max: usize,
    },
    /// The initial noise has a NaN or infinite value.
    NonFiniteNoise {
        /// The first such value's index in the flat state.
        index: usize,
    },
    /// The field returned a NaN or infinite velocity.
    NonFiniteVelocity {
        /// The 0-based integration step.
        step: usize,
        /// The first such value's index in the flat state.
        index: usize,
    },
}

impl fmt::Display for FlowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FlowError::ZeroSteps => f.write_str("flow sampling needs at least one step"),
            FlowError::TooManySteps { steps, max } => {
                write!(f, "{steps} flow steps are above the limit of {max}")
            }
            FlowError::NonFiniteNoise { index } => {
                write!(f, "noise value {index} is NaN or infinite")
            }
            FlowError::NonFiniteVelocity { step, index } => write!(
                f,
                "the velocity field returned a NaN or infinite value at step {step}, index {index}"
            ),
        }
    }
}

impl core::error::Error for FlowError {}

/// An error of [`sample_flow`]: the sampler's own, or the field's, passed through.
#[derive(Debug, Clone, PartialEq)]
pub enum FlowSampleError<E> {
    /// The options, the noise or a velocity failed the sampler's checks.
    Flow(FlowError),
    /// The velocity field failed, with its own error.
    Field(E),
}

impl<E> From<FlowError> for FlowSampleError<E> {
    fn from(e: FlowError) -> Self {
        FlowSampleError::Flow(e)
    }
}

impl<E: fmt::Display> fmt::Display for FlowSampleError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FlowSampleError::Flow(e) => e.fmt(f),
            FlowSampleError::Field(e) => write!(f, "velocity field: {e}"),
        }
    }
}

impl<E: fmt::Debug + fmt::Display> core::error::Error for FlowSampleError<E> {}

/// The time after `i` of `steps` uniform steps: `t_i = 1 - i / steps`,
/// exactly 1 at `i = 0` and exactly 0 at `i = steps`.
pub fn timestep(i: usize, steps: usize) -> f32 {
    debug_assert!(i <= steps && steps > 0);
    ((steps - i) as f64 / steps as f64) as f32
}

/// Integrates `dx/dt = field(x, t)` from `t = 1` to `t = 0`: `x` holds the
/// noise on entry and the sample on exit (on `Err` it holds a partial state).
pub fn sample_flow<F: VelocityField>(
    field: &mut F,
    x: &mut [f32],
    opts: &FlowOptions,
) -> Result<(), FlowSampleError<F::Error>> {
    sample_flow_with_progress(field, x, opts, &mut |_, _| {})
}

/// [`sample_flow`] that calls `progress(done, steps)` after each step.
pub fn sample_flow_with_progress<F: VelocityField>(
    field: &mut F,
    x: &mut [f32],
    opts: &FlowOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(), FlowSampleError<F::Error>> {
    opts.check()?;
    let steps = opts.steps;
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(FlowError::NonFiniteNoise { index }.into());
    }
    let n = x.len();
    let mut eval = |x: &[f32], t: f32, out: &mut [f32], step: usize| {
        field.velocity(x, t, out).map_err(FlowSampleError::Field)?;
        match out.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(FlowSampleError::Flow(FlowError::NonFiniteVelocity {
                step,
                index,
            })),
            None => Ok(()),
        }
    };
    let mut v = alloc::vec![0.0f32; n];
    match opts.sampler {
        Sampler::Euler => {
            for i in 0..steps {
                let (t, next) = (timestep(i, steps), timestep(i + 1, steps));
                eval(x, t, &mut v, i)?;
                axpy(x, next - t, &v);
                progress(i + 1, steps);
            }
        }
        Sampler::Heun => {
            let mut predicted = alloc::vec![0.0f32; n];
            let mut v_end = alloc::vec![0.0f32; n];
            for i in 0..steps {
                let (t, next) = (timestep(i, steps), timestep(i + 1, steps));
                let h = next - t;
                eval(x, t, &mut v, i)?;
                predicted.copy_from_slice(x);
                axpy(&mut predicted, h, &v);
                eval(&predicted, next, &mut v_end, i)?;
                for ((xi, a), b) in x.iter_mut().zip(&v).zip(&v_end) {
                    *xi += 0.5 * h * (a + b);
                }
                progress(i + 1, steps);
            }
        }
        Sampler::DpmSolver2 => {
            let mut v_prev: Vec<f32> = alloc::vec![0.0f32; n];
            let mut h_prev = 0.0f32;
            for i in 0..steps {
                let (t, next) = (timestep(i, steps), timestep(i + 1, steps));
                let h = next - t;
                eval(x, t, &mut v, i)?;
                if i == 0 {
                    axpy(x, h, &v);
                } else {
                    // AB2 on a variable grid: v_i + (h / (2 h_prev)) (v_i - v_{i-1}).
                    let r = 0.5 * h / h_prev;
                    for ((xi, a), b) in x.iter_mut().zip(&v).zip(&v_prev) {
                        *xi += h * ((1.0 + r) * a - r * b);
                    }
                }
                core::mem::swap(&mut v, &mut v_prev);
                h_prev = h;
                progress(i + 1, steps);
            }
        }
    }
    Ok(())
}

/// `x += a * v`.
fn axpy(x: &mut [f32], a: f32, v: &[f32]) {
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi += a * vi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use alloc::vec;

    /// The exact probability-flow velocity when the data are N(mu, sigma^2)
    /// per coordinate: the marginal at t is N(m, s^2) with m = (1 - t) mu and
    /// s^2 = (1 - t)^2 sigma^2 + t^2, so v = m' + (s'/s)(x - m), and the flow
    /// from t = 1 maps x to mu + sigma x.
    struct Gaussian {
        mu: f64,
        sigma: f64,
        calls: usize,
    }

    impl VelocityField for Gaussian {
        type Error = ();

        fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), ()> {
            self.calls += 1;
            let t = t as f64;
            let (mu, s2) = (self.mu, self.sigma * self.sigma);
            let m = (1.0 - t) * mu;
            let var = (1.0 - t) * (1.0 - t) * s2 + t * t;
            // s'/s = (d var / dt) / (2 var).
            let k = (t - (1.0 - t) * s2) / var;
            for (o, &xi) in out.iter_mut().zip(x) {
                *o = (-mu + k * (xi as f64 - m)) as f32;
            }
            Ok(())
        }
    }

    fn max_error(sampler: Sampler, steps: usize) -> f64 {
        let mut noise = vec![0.0f32; 512];
        Rng::new(0).fill_normal(&mut noise);
        let mut x = noise.clone();
        let mut field = Gaussian {
            mu: 0.7,
            sigma: 0.2,
            calls: 0,
        };
        sample_flow(&mut field, &mut x, &FlowOptions { steps, sampler }).unwrap();
        assert_eq!(field.calls, sampler.evaluations(steps));
        x.iter()
            .zip(&noise)
            .map(|(&xi, &z)| (xi as f64 - (0.7 + 0.2 * z as f64)).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn errors_shrink_at_the_expected_order() {
        for (sampler, order) in [
            (Sampler::Euler, 1),
            (Sampler::Heun, 2),
            (Sampler::DpmSolver2, 2),
        ] {
            let errors: Vec<f64> = [8, 16, 32].iter().map(|&n| max_error(sampler, n)).collect();
            for w in errors.windows(2) {
                let ratio = w[0] / w[1];
                let want = (1 << order) as f64;
                assert!(
                    (ratio / want - 1.0).abs() < 0.25,
                    "{sampler:?}: errors {errors:?}, ratio {ratio} vs {want}"
                );
            }
        }
    }

    #[test]
    fn constant_velocity_is_integrated_exactly_by_every_sampler() {
        struct Constant;
        impl VelocityField for Constant {
            type Error = ();
            fn velocity(&mut self, _: &[f32], _: f32, out: &mut [f32]) -> Result<(), ()> {
                out.fill(0.5);
                Ok(())
            }
        }
        for sampler in [Sampler::Euler, Sampler::Heun, Sampler::DpmSolver2] {
            let mut x = vec![1.0f32, -2.0];
            sample_flow(&mut Constant, &mut x, &FlowOptions { steps: 4, sampler }).unwrap();
            // x(0) = x(1) - 0.5; every step adds -0.125, exact in binary.
            assert_eq!(x, vec![0.5, -2.5], "{sampler:?}");
        }
    }

    #[test]
    fn time_grid_is_uniform_from_one_to_zero() {
        assert_eq!(timestep(0, 3), 1.0);
        assert_eq!(timestep(3, 3), 0.0);
        assert_eq!(timestep(1, 4), 0.75);
        let mut seen = Vec::new();
        struct Times<'a>(&'a mut Vec<f32>);
        impl VelocityField for Times<'_> {
            type Error = ();
            fn velocity(&mut self, _: &[f32], t: f32, out: &mut [f32]) -> Result<(), ()> {
                self.0.push(t);
                out.fill(0.0);
                Ok(())
            }
        }
        let opts = FlowOptions {
            steps: 2,
            sampler: Sampler::Heun,
        };
        sample_flow(&mut Times(&mut seen), &mut [0.0], &opts).unwrap();
        assert_eq!(seen, vec![1.0, 0.5, 0.5, 0.0]);
    }

    #[test]
    fn progress_reports_every_step() {
        let mut field = Gaussian {
            mu: 0.0,
            sigma: 1.0,
            calls: 0,
        };
        let mut seen = Vec::new();
        let opts = FlowOptions {
            steps: 3,
            sampler: Sampler::DpmSolver2,
        };
        sample_flow_with_progress(&mut field, &mut [0.1, 0.2], &opts, &mut |i, n| {
            seen.push((i, n))
        })
        .unwrap();
        assert_eq!(seen, vec![(1, 3), (2, 3), (3, 3)]);
    }

    /// Fails on its `fail_at`-th call (1-based), or returns NaN at index 1.
    struct Failing {
        calls: usize,
        fail_at: usize,
        nan: bool,
    }

    impl VelocityField for Failing {
        type Error = &'static str;
        fn velocity(&mut self, _: &[f32], _: f32, out: &mut [f32]) -> Result<(), &'static str> {
            self.calls += 1;
            out.fill(1.0);
            if self.calls == self.fail_at {
                if !self.nan {
                    return Err("model failed");
                }
                out[1] = f32::NAN;
            }
            Ok(())
        }
    }

    #[test]
    fn field_errors_pass_through_and_stop_sampling() {
        for sampler in [Sampler::Euler, Sampler::Heun, Sampler::DpmSolver2] {
            let mut field = Failing {
                calls: 0,
                fail_at: 3,
                nan: false,
            };
            let opts = FlowOptions { steps: 5, sampler };
            let r = sample_flow(&mut field, &mut [0.0; 4], &opts);
            assert_eq!(r, Err(FlowSampleError::Field("model failed")));
            assert_eq!(field.calls, 3);
            let mut field = Failing {
                calls: 0,
                fail_at: 3,
                nan: true,
            };
            let r = sample_flow(&mut field, &mut [0.0; 4], &opts);
            // The third call is in step 2 for one-evaluation samplers, step 1 for Heun.
            let step = if sampler == Sampler::Heun { 1 } else { 2 };
            assert_eq!(
                r,
                Err(FlowSampleError::Flow(FlowError::NonFiniteVelocity {
                    step,
                    index: 1
                }))
            );
        }
        let e: FlowSampleError<&str> = FlowSampleError::Field("model failed");
        assert_eq!(alloc::format!("{e}"), "velocity field: model failed");
    }

    #[test]
    fn rejects_zero_or_too_many_steps_and_non_finite_noise() {
        let mut field = Gaussian {
            mu: 0.0,
            sigma: 1.0,
            calls: 0,
        };
        let zero = FlowOptions {
            steps: 0,
            sampler: Sampler::Euler,
        };
        assert_eq!(
            sample_flow(&mut field, &mut [0.0], &zero),
            Err(FlowSampleError::Flow(FlowError::ZeroSteps))
        );
        let many = FlowOptions {
            steps: MAX_STEPS + 1,
            sampler: Sampler::Euler,
        };
        assert_eq!(
            sample_flow(&mut field, &mut [0.0], &many),
            Err(FlowSampleError::Flow(FlowError::TooManySteps {
                steps: MAX_STEPS + 1,
                max: MAX_STEPS
            }))
        );
        assert_eq!(field.calls, 0, "nothing runs before the check");
        assert_eq!(
            sample_flow(
                &mut field,
                &mut [0.0, f32::INFINITY],
                &FlowOptions::default()
            ),
            Err(FlowSampleError::Flow(FlowError::NonFiniteNoise {
                index: 1
            }))
        );
        assert_eq!(field.calls, 0);
    }
}
