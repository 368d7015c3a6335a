//! Progress reports and cancellation of long model work.
//!
//! A caller's callback sees every model evaluation before it runs and can
//! stop the work by returning `false`: the engine then returns
//! [`EngineError::Cancelled`], never a partial result.

use nexus_core::flow::VelocityField;
use web_time::Instant;

use crate::error::EngineError;

/// The stages of a generation, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// The condition encoder on the input points.
    Condition,
    /// The octree levels of the vertex denoiser.
    Vertices,
    /// The topology denoiser's latents.
    Topology,
    /// The topology decoder, then edge and face decoding.
    Decode,
    /// Consistent, outward winding.
    Orient,
    /// Quadric edge collapse of a denser decoding to the budget.
    Simplify,
}

impl Stage {
    /// The stage's name in reports and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Condition => "condition",
            Stage::Vertices => "vertices",
            Stage::Topology => "topology",
            Stage::Decode => "decode",
            Stage::Orient => "orient",
            Stage::Simplify => "simplify",
        }
    }
}

/// Where the work is: `step` of `steps` model evaluations of `stage` (of
/// octree `level` for the vertex stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// The stage at work.
    pub stage: Stage,
    /// The octree level being grown, in [`Stage::Vertices`] only.
    pub level: Option<u8>,
    /// The evaluation about to run, 0-based.
    pub step: usize,
    /// The evaluations of this stage (of this level for the vertex stage).
    pub steps: usize,
    /// A check within a step, not a step: long work without model
    /// evaluations (the surface decoding) asks about every
    /// [`HEARTBEAT_SECONDS`] whether to go on, so that a cancel takes effect
    /// soon. It counts toward no total.
    pub heartbeat: bool,
}

/// Seconds between two heartbeats (see [`Progress::heartbeat`]).
pub const HEARTBEAT_SECONDS: f64 = 0.02;

/// The callback type: return `false` to cancel.
pub type ProgressFn<'a> = dyn FnMut(&Progress) -> bool + 'a;

/// A `keep_going` for core's long loops: a [`Progress::heartbeat`] of
/// `stage` to `callback` at most every [`HEARTBEAT_SECONDS`] (the checks
/// in between answer `true` at once), remembering a `false`.
pub(crate) fn heartbeat<'a, 'b>(
    callback: &'a mut ProgressFn<'b>,
    stage: Stage,
) -> impl FnMut() -> bool + use<'a, 'b> {
    let mut last = Instant::now();
    let mut stopped = false;
    move || {
        if !stopped && last.elapsed().as_secs_f64() >= HEARTBEAT_SECONDS {
            last = Instant::now();
            stopped = !callback(&Progress {
                stage,
                level: None,
                step: 0,
                steps: 1,
                heartbeat: true,
            });
        }
        !stopped
    }
}

/// Reports `progress`, and turns a `false` answer into
/// [`EngineError::Cancelled`].
pub(crate) fn report(callback: &mut ProgressFn<'_>, progress: Progress) -> Result<(), EngineError> {
    if callback(&progress) {
        Ok(())
    } else {
        Err(EngineError::Cancelled)
    }
}

/// A velocity field that reports each evaluation before running it.
pub(crate) struct Watched<'a, 'b, F> {
    pub field: F,
    pub stage: Stage,
    pub level: Option<u8>,
    pub step: usize,
    pub steps: usize,
    pub callback: &'a mut ProgressFn<'b>,
}

impl<F: VelocityField<Error = EngineError>> VelocityField for Watched<'_, '_, F> {
    type Error = EngineError;

    fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), EngineError> {
        report(
            self.callback,
            Progress {
                stage: self.stage,
                level: self.level,
                step: self.step,
                steps: self.steps,
                heartbeat: false,
            },
        )?;
        self.step += 1;
        self.field.velocity(x, t, out)
    }
}
