//! Progress reports and cancellation of long model work.
//!
//! A caller's callback sees every model evaluation before it runs and can
//! stop the work by returning `false`: the engine then returns
//! [`EngineError::Cancelled`], never a partial result.

use nexus_core::flow::VelocityField;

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
    pub stage: Stage,
    pub level: Option<u8>,
    pub step: usize,
    pub steps: usize,
}

/// The callback type: return `false` to cancel.
pub type ProgressFn<'a> = dyn FnMut(&Progress) -> bool + 'a;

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
            },
        )?;
        self.step += 1;
        self.field.velocity(x, t, out)
    }
}
