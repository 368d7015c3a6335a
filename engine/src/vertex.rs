//! The vertex stage of a bundle: the condition encoder
//! and the vertex denoiser, which grows the octree of the vertices from the
//! root to depth D, one flow per level.
//!
//! At level `d` the tokens are the occupied nodes of level `d - 1` in Morton
//! order; each carries 8 analog child bits that are integrated from noise
//! (t = 1) to data (t = 0) and read back by a [`Selection`] (bits above 0,
//! or the expected count of the likeliest children) with the keep-one-child
//! rule of `nexus_core::occupancy`. Besides the condition
//! tokens, the denoiser reads `near`: each child's distance to the nearest
//! point in child cells (`nexus_core::occupancy::child_distances`), a direct
//! local view of the point cloud. A bundle may measure `near` to more points
//! than the encoder reads (`dims.near_points`): the encoder's spacing is far
//! wider than the cells of the deep levels. Noise comes from one
//! `Rng::new(seed)`, level after level, so a seed fixes the vertex set.
//!
//! Untrusted input: points and normals must be finite and as many; the
//! number of occupied parents per level is capped at [`MAX_LEVEL_TOKENS`]
//! (attention memory grows as N^2), so a run-away octree is an `Err`.

use nexus_core::flow::{sample_flow, FlowOptions, FlowSampleError, VelocityField};
use nexus_core::mesh::{dequantize_point, quantize_point};
use nexus_core::morton::{morton_decode, morton_encode};
use nexus_core::occupancy::{child_distances, Selection};
use nexus_core::octree::{child_cells, node_centre};
use nexus_core::sample::{cover_points, farthest_point_sampling};
use nexus_core::spatial::KdTree;
use nexus_core::surface::nearest_vertices;
use nexus_core::Rng;
use tract_onnx::prelude::{tensor1, Tensor};
use web_time::Instant;

use crate::bundle::Bundle;
use crate::contract::ModelKind;
use crate::error::EngineError;
use crate::model::{matrix, values, OnnxModel};
use crate::pipeline::MAX_FACE_BUDGET;
use crate::points::{check_points_and_normals, prepare_points, PreparedPoints};
use crate::progress::{ProgressFn, Stage, Watched};
use crate::topology::parse_sampler;

const CONDITION_ENCODER: &str = ModelKind::ConditionEncoder.name();
const VERTEX_DENOISER: &str = ModelKind::VertexDenoiser.name();

/// Most occupied parents of one level (the denoiser's tokens).
pub const MAX_LEVEL_TOKENS: usize = 8192;

/// The vertex models of one bundle.
#[derive(Debug, Clone)]
pub struct VertexModels {
    /// `None` when the bundle came without the file (`Bundle::from_available_files`):
    /// generation from farthest point vertices does not need it.
    pub encoder: Option<OnnxModel>,
    /// The vertex denoiser; `None` as for `encoder`.
    pub denoiser: Option<OnnxModel>,
    /// The octree depth D the denoiser was trained to.
    pub depth: u8,
    /// Points the condition encoder takes (P).
    pub points: usize,
    /// Points `near` measures to (at least P).
    pub near_points: usize,
    /// Condition tokens (M, the farthest-point-sampled queries).
    pub tokens: usize,
    /// The bundle's vertex sampling defaults (steps per level).
    pub flow: FlowOptions,
    /// The bundle's default child selection.
    pub selection: Selection,
}

/// The condition of one point cloud: its tokens `[M, C]` for the
/// cross-attention, and a k-d tree of its points for the denoiser's `near`
/// input (each child's distance to the nearest point, in child cells).
#[derive(Debug, Clone)]
pub struct Condition {
    tokens: Tensor,
    points: KdTree,
}

/// The vertices grown by [`VertexModels::grow`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grown {
    /// Cells at the final level, in Morton order.
    pub cells: Vec<[u32; 3]>,
    /// The level of `cells`.
    pub level: u8,
    /// Occupied nodes after each level `1..=level`.
    pub per_level: Vec<usize>,
    /// Seconds each level took to grow (empty for vertices that were not
    /// grown level by level).
    pub level_seconds: Vec<f64>,
}

/// Where the vertices of a generation come from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum VertexSource {
    /// Farthest point sampling of the input points,
    /// [`budget_vertices`]`(faces)` of them, on the grid of the final level:
    /// no model runs. The default, since it gives the closer mesh: on the
    /// 96 val meshes CD 0.017 and HD 0.117, against the shipped vertex
    /// models' 0.039 and 0.266.
    #[default]
    Farthest,
    /// The bundle's vertex models grow the octree ([`VertexModels::grow`]);
    /// with `cover`, [`Grown::cover`] gives the parts of the surface they
    /// left bare vertices, `cover` median vertex spacings apart.
    Learned {
        /// Spacing of the cover's vertices, in median vertex spacings;
        /// `None`: no cover.
        cover: Option<f32>,
    },
}

impl VertexSource {
    /// The source of a name, `farthest` or `learned` (with `cover`).
    pub fn from_name(name: &str, cover: Option<f32>) -> Result<VertexSource, EngineError> {
        match (name, cover) {
            ("farthest", None) => Ok(VertexSource::Farthest),
            ("learned", cover) => Ok(VertexSource::Learned { cover }),
            ("farthest", Some(_)) => Err(EngineError::CoverWithoutModels),
            _ => Err(EngineError::UnknownVertexSource {
                name: name.to_string(),
            }),
        }
    }

    /// The name [`VertexSource::from_name`] reads, `farthest` or `learned`.
    pub fn name(self) -> &'static str {
        match self {
            VertexSource::Farthest => "farthest",
            VertexSource::Learned { .. } => "learned",
        }
    }
}

/// The `count` input points farthest apart (farthest point sampling from
/// point 0) as cells of `level`, in Morton order, duplicates merged.
pub fn farthest_vertices(
    points: &[[f32; 3]],
    count: usize,
    level: u8,
) -> Result<Grown, EngineError> {
    let chosen = farthest_point_sampling(points, count, 0)?;
    Ok(Grown::from_cells(
        chosen
            .iter()
            .map(|&i| quantize_point(points[i as usize], level)),
        level,
    ))
}

/// How [`VertexModels::grow`] samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrowOptions {
    /// The face budget given to the denoiser.
    pub faces: f32,
    /// Stop at this level (at most the model's depth).
    pub level: u8,
    /// Flow steps and sampler of each level.
    pub flow: FlowOptions,
    /// How each level's child bits are read.
    pub selection: Selection,
    /// Seeds the noise of every level, so a seed fixes the vertex set.
    pub seed: u64,
}

/// The vertex count of a face budget (F = 2V on a closed mesh), at least 1:
/// the most nodes a level keeps under [`Selection::Budget`].
pub fn budget_vertices(faces: f32) -> usize {
    (faces as usize / 2).max(1)
}

/// A selection by its manifest name.
pub fn parse_selection(name: &str) -> Result<Selection, EngineError> {
    Selection::from_name(name).ok_or_else(|| EngineError::UnknownSelection {
        name: name.to_string(),
    })
}

/// A vertex model, or the error of a bundle that came without it.
fn loaded<'a>(model: &'a Option<OnnxModel>, name: &str) -> Result<&'a OnnxModel, EngineError> {
    model.as_ref().ok_or_else(|| EngineError::ModelNotLoaded {
        model: name.to_string(),
    })
}

fn missing_dim(name: &str) -> EngineError {
    EngineError::InvalidDims {
        message: format!("the bundle has vertex models but no dims.{name}"),
    }
}

impl VertexModels {
    /// `Err(ModelNotLoaded)` unless both models came with the bundle.
    pub fn check_loaded(&self) -> Result<(), EngineError> {
        loaded(&self.encoder, CONDITION_ENCODER)?;
        loaded(&self.denoiser, VERTEX_DENOISER).map(|_| ())
    }

    /// Loads both vertex models and checks them against the contract.
    pub fn from_bundle(bundle: &Bundle) -> Result<VertexModels, EngineError> {
        let dims = &bundle.manifest().dims;
        let points = dims.points.ok_or_else(|| missing_dim("points"))?;
        let near_points = dims.near_points.unwrap_or(points).max(points);
        let tokens = dims
            .condition_tokens
            .ok_or_else(|| missing_dim("condition_tokens"))?;
        let stage = bundle
            .manifest()
            .sampler
            .as_ref()
            .and_then(|s| s.vertex.as_ref());
        let flow = match stage {
            Some(s) => FlowOptions {
                steps: s.steps,
                sampler: parse_sampler(&s.sampler)?,
            },
            None => FlowOptions::default(),
        };
        // absent: the threshold reading of bundles older than the field
        let selection = stage
            .and_then(|s| s.selection.as_deref())
            .map(parse_selection)
            .transpose()?
            .unwrap_or_default();
        let optional = |kind: ModelKind| {
            bundle
                .has_model(kind.name())
                .then(|| kind.load(bundle))
                .transpose()
        };
        let denoiser = optional(ModelKind::VertexDenoiser)?;
        // the level embedding has a row for each level 0..=D it was trained
        // to; a deeper manifest would index past it (issue 28: a tract panic)
        if let Some(rows) = denoiser.as_ref().and_then(|d| d.table_rows("level")) {
            if usize::from(dims.depth) >= rows {
                return Err(EngineError::InvalidDims {
                    message: format!(
                        "dims.depth {} is deeper than the {} levels the vertex denoiser was trained to",
                        dims.depth,
                        rows.saturating_sub(1)
                    ),
                });
            }
        }
        Ok(VertexModels {
            encoder: optional(ModelKind::ConditionEncoder)?,
            denoiser,
            depth: dims.depth,
            points,
            near_points,
            tokens,
            flow,
            selection,
        })
    }

    /// Normalized points with unit normals for [`VertexModels::condition`]:
    /// at most [`VertexModels::near_points`] of the input (a seeded choice),
    /// the first [`VertexModels::points`] of them a uniform subset.
    pub fn prepare(
        &self,
        points: &[[f32; 3]],
        normals: &[[f32; 3]],
        seed: u64,
    ) -> Result<PreparedPoints, EngineError> {
        prepare_points(points, normals, self.near_points, self.points, seed)
    }

    /// The condition of normalized points with unit normals: the encoder
    /// reads the first [`VertexModels::points`] of them, its queries the
    /// first [`VertexModels::tokens`] of a farthest point sampling of those
    /// from point 0; `near` measures to all of them.
    pub fn condition(
        &self,
        points: &[[f32; 3]],
        normals: &[[f32; 3]],
    ) -> Result<Condition, EngineError> {
        check_points_and_normals(points, normals)?;
        if points.is_empty() {
            return Err(EngineError::TooFewPoints { found: 0, min: 1 });
        }
        let read = points.len().min(self.points);
        let rows = |idx: &mut dyn Iterator<Item = usize>| -> Vec<f32> {
            idx.flat_map(|i| {
                let (p, n) = (points[i], normals[i]);
                [p[0], p[1], p[2], n[0], n[1], n[2]]
            })
            .collect()
        };
        let queries = farthest_point_sampling(&points[..read], self.tokens, 0)?;
        let all = rows(&mut (0..read));
        let chosen = rows(&mut queries.iter().map(|&i| i as usize));
        let out = loaded(&self.encoder, CONDITION_ENCODER)?.run(vec![
            ("points", matrix("points", read, 6, &all)?),
            ("queries", matrix("queries", queries.len(), 6, &chosen)?),
        ])?;
        let tokens = out
            .into_iter()
            .next()
            .ok_or_else(|| EngineError::OutputType {
                model: CONDITION_ENCODER.to_string(),
                tensor: "condition".to_string(),
            })?;
        let points = KdTree::new(points)?;
        Ok(Condition { tokens, points })
    }

    /// Grows the octree from the root to `options.level`, reporting every
    /// denoiser evaluation to `progress` (which may cancel).
    pub fn grow(
        &self,
        condition: &Condition,
        options: &GrowOptions,
        progress: &mut ProgressFn<'_>,
    ) -> Result<Grown, EngineError> {
        if options.level == 0 || options.level > self.depth {
            return Err(EngineError::Depth {
                depth: options.level,
                max: self.depth,
            });
        }
        if !(options.faces >= 1.0 && options.faces <= MAX_FACE_BUDGET as f32) {
            return Err(EngineError::FaceBudget {
                faces: options.faces as u64,
                max: MAX_FACE_BUDGET,
            });
        }
        let mut rng = Rng::new(options.seed);
        let mut nodes: Vec<[u32; 3]> = vec![[0, 0, 0]];
        let mut per_level = Vec::with_capacity(usize::from(options.level));
        let mut level_seconds = Vec::with_capacity(usize::from(options.level));
        let faces = tensor1(&[options.faces]);
        for level in 1..=options.level {
            let start = Instant::now();
            if nodes.len() > MAX_LEVEL_TOKENS {
                return Err(EngineError::TooLarge {
                    what: "the occupied nodes of one octree level",
                    size: nodes.len(),
                    limit: MAX_LEVEL_TOKENS,
                });
            }
            let centres: Vec<f32> = nodes
                .iter()
                .flat_map(|&q| node_centre(q, level - 1))
                .collect();
            let near = child_distances(&nodes, level, &condition.points);
            let field = LevelField {
                model: loaded(&self.denoiser, VERTEX_DENOISER)?,
                parents: matrix("parents", nodes.len(), 3, &centres)?,
                near: matrix("near", nodes.len(), 8, &near)?,
                level: tensor1(&[i64::from(level)]),
                condition: condition.tokens.clone(),
                faces: faces.clone(),
                tokens: nodes.len(),
            };
            let mut watched = Watched {
                field,
                stage: Stage::Vertices,
                level: Some(level),
                step: 0,
                steps: options.flow.sampler.evaluations(options.flow.steps),
                callback: progress,
            };
            let mut x = vec![0.0f32; nodes.len() * 8];
            rng.fill_normal(&mut x);
            sample_flow(&mut watched, &mut x, &options.flow).map_err(|e| match e {
                FlowSampleError::Flow(e) => EngineError::Flow(e),
                FlowSampleError::Field(e) => e,
            })?;
            let occupancy = options
                .selection
                .occupancy(&x, budget_vertices(options.faces));
            nodes = child_cells(&nodes, &occupancy);
            per_level.push(nodes.len());
            level_seconds.push(start.elapsed().as_secs_f64());
        }
        Ok(Grown {
            cells: nodes,
            level: options.level,
            per_level,
            level_seconds,
        })
    }
}

impl Grown {
    /// The vertex set of `cells` at `level`: Morton order, duplicates merged,
    /// and the occupied nodes of each level (the runs of equal Morton
    /// prefixes; for a grown octree they are the counts it grew).
    fn from_cells(cells: impl IntoIterator<Item = [u32; 3]>, level: u8) -> Grown {
        let mut codes: Vec<u64> = cells.into_iter().map(morton_encode).collect();
        codes.sort_unstable();
        codes.dedup();
        let per_level = (1..=level)
            .map(|l| {
                let shift = 3 * u32::from(level - l);
                1 + codes
                    .windows(2)
                    .filter(|w| w[0] >> shift != w[1] >> shift)
                    .count()
            })
            .collect();
        Grown {
            cells: codes.into_iter().map(morton_decode).collect(),
            level,
            per_level,
            level_seconds: Vec::new(),
        }
    }

    /// Gives the bare parts of the surface vertices: the input points that
    /// [`cover_points`] picks to bring every point within `factor` times the
    /// median vertex spacing of a vertex, at most `max_added`, as cells of
    /// the final level (duplicates merged, Morton order kept). Returns how
    /// many cells were added.
    pub fn cover(
        &mut self,
        points: &[[f32; 3]],
        factor: f32,
        max_added: usize,
    ) -> Result<usize, EngineError> {
        let positions: Vec<[f32; 3]> = self
            .cells
            .iter()
            .map(|&q| dequantize_point(q, self.level))
            .collect();
        // the vertex spacing (0 for fewer than two vertices: nothing to measure by)
        let (_, spacing) = nearest_vertices(&positions, 0);
        if spacing <= 0.0 {
            return Ok(0);
        }
        let added = cover_points(points, &positions, factor * spacing as f32, max_added)?;
        let before = self.cells.len();
        let level = self.level;
        let cells = self.cells.iter().copied().chain(
            added
                .iter()
                .map(|&i| quantize_point(points[i as usize], level)),
        );
        *self = Grown::from_cells(cells.collect::<Vec<_>>(), level);
        Ok(self.cells.len() - before)
    }
}

/// The denoiser at one level's parents.
struct LevelField<'a> {
    model: &'a OnnxModel,
    parents: Tensor,
    near: Tensor,
    level: Tensor,
    condition: Tensor,
    faces: Tensor,
    tokens: usize,
}

impl VelocityField for LevelField<'_> {
    type Error = EngineError;

    fn velocity(&mut self, x: &[f32], t: f32, out: &mut [f32]) -> Result<(), EngineError> {
        let result = self.model.run(vec![
            ("bits", matrix("bits", self.tokens, 8, x)?),
            ("t", tensor1(&[t])),
            ("level", self.level.clone()),
            ("parents", self.parents.clone()),
            ("near", self.near.clone()),
            ("condition", self.condition.clone()),
            ("faces", self.faces.clone()),
        ])?;
        let v = values(self.model, "velocity", &result[0])?;
        if v.len() != out.len() {
            return Err(EngineError::Length {
                what: "the velocity output",
                expected: out.len(),
                found: v.len(),
            });
        }
        out.copy_from_slice(&v);
        Ok(())
    }
}
