//! One ONNX model run by tract, with its input and output names checked.
//!
//! The graph is loaded from bytes (`model_for_read`, so it works without a
//! file system), keeps its symbolic shapes (the dynamic `V` and `F` axes),
//! and is optimized once into one plan that serves every size.
//!
//! Untrusted input: the ONNX bytes (tract reports parse errors, named after
//! the model) and the tensors passed to [`OnnxModel::run`], whose shapes are
//! checked against the manifest before tract sees them, so a wrong shape is
//! an `Err`, never a panic inside tract.

use std::collections::BTreeMap;
use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;
use tract_onnx::tract_hir::internal::DimLike;

use crate::bundle::{Dim, TensorSpec};
use crate::error::{tract_message, EngineError};

pub use tract_onnx::prelude::Tensor;

/// A loaded, optimized model.
#[derive(Debug, Clone)]
pub struct OnnxModel {
    name: String,
    plan: Arc<TypedRunnableModel>,
    inputs: Vec<TensorSpec>,
    outputs: Vec<TensorSpec>,
    /// The rows of each table that a graph input indexes directly (an
    /// embedding's Gather): an index past them would panic inside tract.
    table_rows: BTreeMap<String, usize>,
}

/// For each graph input that is the indices of a Gather on a table of
/// known shape, the table's row count.
fn gathered_rows(model: &InferenceModel) -> BTreeMap<String, usize> {
    let mut rows = BTreeMap::new();
    for node in model.nodes() {
        if node.op.name() != "Gather" || node.inputs.len() != 2 {
            continue;
        }
        let source = model.node(node.inputs[1].node);
        if !source.inputs.is_empty() || !model.inputs.contains(&node.inputs[1]) {
            continue;
        }
        let Ok(fact) = model.outlet_fact(node.inputs[0]) else {
            continue;
        };
        if let Some(n) = fact
            .shape
            .concretize()
            .and_then(|s| s.first().and_then(|d| d.to_usize().ok()))
        {
            let entry = rows.entry(source.name.clone()).or_insert(n);
            *entry = (*entry).min(n);
        }
    }
    rows
}

fn names(specs: &[TensorSpec]) -> Vec<String> {
    specs.iter().map(|s| s.name.clone()).collect()
}

impl OnnxModel {
    /// Parses `bytes` as ONNX and optimizes it. `inputs` and `outputs` are
    /// the manifest's specs: when not empty, their names must be the graph's
    /// (in order), and their shapes are checked on every run. When empty,
    /// the graph's names are taken, without shape checks.
    pub fn load(
        name: &str,
        bytes: &[u8],
        inputs: &[TensorSpec],
        outputs: &[TensorSpec],
    ) -> Result<OnnxModel, EngineError> {
        let onnx_err = |e: TractError| EngineError::Onnx {
            model: name.to_string(),
            message: tract_message(&e),
        };
        let mut reader = bytes;
        let model = tract_onnx::onnx()
            .model_for_read(&mut reader)
            .map_err(onnx_err)?;
        let graph_inputs: Vec<String> = model
            .input_outlets()
            .map_err(onnx_err)?
            .iter()
            .map(|o| model.node(o.node).name.clone())
            .collect();
        let graph_outputs: Vec<String> = model
            .output_outlets()
            .map_err(onnx_err)?
            .iter()
            .map(|&o| {
                model
                    .outlet_label(o)
                    .map_or_else(|| model.node(o.node).name.clone(), str::to_string)
            })
            .collect();
        let check = |kind, specs: &[TensorSpec], graph: Vec<String>| {
            if specs.is_empty() {
                return Ok(graph
                    .into_iter()
                    .map(|name| TensorSpec { name, shape: None })
                    .collect());
            }
            if names(specs) != graph {
                return Err(EngineError::WrongNames {
                    model: name.to_string(),
                    kind,
                    expected: names(specs),
                    found: graph,
                });
            }
            Ok(specs.to_vec())
        };
        let inputs = check("ONNX inputs", inputs, graph_inputs)?;
        let outputs = check("ONNX outputs", outputs, graph_outputs)?;
        let table_rows = gathered_rows(&model);
        let typed = model.into_optimized().map_err(onnx_err)?;
        for (i, spec) in inputs.iter().enumerate() {
            check_declared(
                name,
                spec,
                typed.input_fact(i).map_err(onnx_err)?.shape.dims(),
            )?;
        }
        for (i, spec) in outputs.iter().enumerate() {
            check_declared(
                name,
                spec,
                typed.output_fact(i).map_err(onnx_err)?.shape.dims(),
            )?;
        }
        let plan = typed.into_runnable().map_err(onnx_err)?;
        Ok(OnnxModel {
            name: name.to_string(),
            plan,
            inputs,
            outputs,
            table_rows,
        })
    }

    /// Replaces the shapes of the specs (same order as [`OnnxModel::inputs`]
    /// and [`OnnxModel::outputs`]) and checks them against the graph.
    pub(crate) fn set_shapes(
        &mut self,
        inputs: Vec<Vec<Dim>>,
        outputs: Vec<Vec<Dim>>,
    ) -> Result<(), EngineError> {
        let graph = self.plan.model();
        let onnx_err = |e: TractError| EngineError::Onnx {
            model: self.name.clone(),
            message: tract_message(&e),
        };
        for (i, (spec, shape)) in self.inputs.iter_mut().zip(inputs).enumerate() {
            spec.shape = Some(shape);
            check_declared(
                &self.name,
                spec,
                graph.input_fact(i).map_err(onnx_err)?.shape.dims(),
            )?;
        }
        for (i, (spec, shape)) in self.outputs.iter_mut().zip(outputs).enumerate() {
            spec.shape = Some(shape);
            check_declared(
                &self.name,
                spec,
                graph.output_fact(i).map_err(onnx_err)?.shape.dims(),
            )?;
        }
        Ok(())
    }

    /// How many rows the table indexed by input `input` has, when the
    /// graph says (the vertex denoiser's level embedding: depth + 1).
    pub fn table_rows(&self, input: &str) -> Option<usize> {
        self.table_rows.get(input).copied()
    }

    /// The model's name in the manifest, which every error message names.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The inputs in graph order, with the shapes each run checks.
    pub fn inputs(&self) -> &[TensorSpec] {
        &self.inputs
    }

    /// The outputs in graph order, with the shapes each run checks.
    pub fn outputs(&self) -> &[TensorSpec] {
        &self.outputs
    }

    /// Runs the model on named inputs (any order, each exactly once) and
    /// returns the outputs in the graph's order. Shapes are checked against
    /// the manifest specs, symbols (`V`, `F`) binding consistently across
    /// inputs and outputs.
    pub fn run(&self, inputs: Vec<(&str, Tensor)>) -> Result<Vec<Tensor>, EngineError> {
        self.run_until(inputs, &mut || true)
    }

    /// [`OnnxModel::run`], asking `keep_going` before each node of the
    /// graph: `false` stops the run with [`EngineError::Cancelled`], so that
    /// a cancel need not wait for a long model run to end.
    pub fn run_until(
        &self,
        inputs: Vec<(&str, Tensor)>,
        keep_going: &mut dyn FnMut() -> bool,
    ) -> Result<Vec<Tensor>, EngineError> {
        let mut given: BTreeMap<&str, Tensor> = BTreeMap::new();
        for (name, t) in inputs {
            if given.insert(name, t).is_some() || !self.inputs.iter().any(|s| s.name == name) {
                return Err(self.wrong_input_names(&given));
            }
        }
        if given.len() != self.inputs.len() {
            return Err(self.wrong_input_names(&given));
        }
        let mut symbols = BTreeMap::new();
        let mut ordered = TVec::new();
        for spec in &self.inputs {
            let t = given
                .remove(spec.name.as_str())
                .ok_or_else(|| self.wrong_input_names(&BTreeMap::new()))?;
            self.check_shape(spec, t.shape(), &mut symbols)?;
            ordered.push(t.into_tvalue());
        }
        let failed = |e: TractError| EngineError::Run {
            model: self.name.clone(),
            message: tract_message(&e),
        };
        let mut cancelled = false;
        let mut state = self.plan.spawn().map_err(failed)?;
        let out = state.run_plan_with_eval(ordered, |ctx, op_state, node, input| {
            if !keep_going() {
                cancelled = true;
                return Err(tract_onnx::tract_core::internal::format_err!("cancelled"));
            }
            tract_onnx::tract_core::plan::eval(ctx, op_state, node, input)
        });
        if cancelled {
            return Err(EngineError::Cancelled);
        }
        let out = out.map_err(failed)?;
        let mut result = Vec::with_capacity(out.len());
        for (spec, v) in self.outputs.iter().zip(out) {
            let t = v.into_tensor();
            if t.datum_type() != f32::datum_type() {
                return Err(EngineError::OutputType {
                    model: self.name.clone(),
                    tensor: spec.name.clone(),
                });
            }
            self.check_shape(spec, t.shape(), &mut symbols)?;
            result.push(t);
        }
        Ok(result)
    }

    fn wrong_input_names(&self, given: &BTreeMap<&str, Tensor>) -> EngineError {
        EngineError::WrongNames {
            model: self.name.clone(),
            kind: "inputs given",
            expected: names(&self.inputs),
            found: given.keys().map(|k| k.to_string()).collect(),
        }
    }

    fn check_shape<'a>(
        &self,
        spec: &'a TensorSpec,
        shape: &[usize],
        symbols: &mut BTreeMap<&'a str, usize>,
    ) -> Result<(), EngineError> {
        let Some(dims) = &spec.shape else {
            return Ok(());
        };
        let mismatch = |symbols: &BTreeMap<&str, usize>| EngineError::ShapeMismatch {
            model: self.name.clone(),
            tensor: spec.name.clone(),
            expected: describe(dims, symbols),
            found: shape.to_vec(),
        };
        if dims.len() != shape.len() {
            return Err(mismatch(symbols));
        }
        for (d, &n) in dims.iter().zip(shape) {
            match d {
                Dim::Fixed(k) if *k != n => return Err(mismatch(symbols)),
                Dim::Fixed(_) => {}
                Dim::Symbol(s) => match symbols.get(s.as_str()) {
                    Some(&k) if k != n => return Err(mismatch(symbols)),
                    Some(_) => {}
                    None => {
                        symbols.insert(s, n);
                    }
                },
            }
        }
        Ok(())
    }
}

/// The graph's declared shape must have the manifest's rank, and its
/// concrete dims must be the manifest's fixed ones (symbolic dims are
/// checked at run time).
fn check_declared(model: &str, spec: &TensorSpec, declared: &[TDim]) -> Result<(), EngineError> {
    let Some(dims) = &spec.shape else {
        return Ok(());
    };
    let fits = dims.len() == declared.len()
        && dims
            .iter()
            .zip(declared)
            .all(|(d, g)| match (d, g.as_i64()) {
                (Dim::Fixed(k), Some(n)) => i64::try_from(*k) == Ok(n),
                _ => true,
            });
    if !fits {
        return Err(EngineError::WrongSpec {
            model: model.to_string(),
            tensor: spec.name.clone(),
            message: format!(
                "the ONNX graph declares shape {declared:?}, the manifest {}",
                describe(dims, &BTreeMap::new())
            ),
        });
    }
    Ok(())
}

/// `[V=37, 3]`: the expected shape with the symbols bound so far.
fn describe(dims: &[Dim], symbols: &BTreeMap<&str, usize>) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| match d {
            Dim::Fixed(k) => k.to_string(),
            Dim::Symbol(s) => match symbols.get(s.as_str()) {
                Some(k) => format!("{s}={k}"),
                None => s.clone(),
            },
        })
        .collect();
    format!("[{}]", parts.join(", "))
}

/// A `[rows, cols]` f32 tensor from a row-major buffer.
pub fn matrix(
    what: &'static str,
    rows: usize,
    cols: usize,
    data: &[f32],
) -> Result<Tensor, EngineError> {
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(EngineError::Length {
            what,
            expected: rows.saturating_mul(cols),
            found: data.len(),
        });
    }
    Tensor::from_shape(&[rows, cols], data).map_err(|e| EngineError::Run {
        model: what.to_string(),
        message: tract_message(&e),
    })
}

/// The values of an f32 output of `model` (checked f32 by [`OnnxModel::run`]).
pub(crate) fn values(model: &OnnxModel, tensor: &str, t: &Tensor) -> Result<Vec<f32>, EngineError> {
    t.to_plain_array_view::<f32>()
        .map(|v| v.iter().copied().collect())
        .map_err(|_| EngineError::OutputType {
            model: model.name.clone(),
            tensor: tensor.to_string(),
        })
}
