//! How the commands that decode faces from embeddings choose them:
//! `--decode`, `--faces-per-edge` and `--min-face-probability`.

use anyhow::{bail, Result};
use clap::{builder::ArgPredicate, Args, ValueEnum};
use nexus_core::surface::SurfaceOptions;
use nexus_core::topology::DecodeOptions;

/// The rule that turns intervals into faces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DecodeMode {
    /// Greedily by probability, at most two faces per edge, none
    /// overlapping or crossing a kept one, then small holes closed.
    Surface,
    /// The paper's rule: every face whose four intervals are positive (or
    /// whose probability exceeds --min-face-probability).
    Threshold,
}

/// `--faces-per-edge` and `--min-face-probability`: the threshold rule's
/// options (also read by `topology roundtrip`).
#[derive(Args)]
pub struct FaceRule {
    /// With --decode threshold (which it implies): at most N faces on an
    /// edge, the likeliest kept (2: edge-manifold output); default: no cap,
    /// non-manifold faces kept.
    #[arg(long, value_name = "N")]
    pub faces_per_edge: Option<usize>,
    /// Keep a face when σ(face) times the σ of its three edges exceeds P,
    /// in (0, 1): under --decode surface, the first pass's floor (default
    /// 0.0625); under threshold, instead of all four intervals positive.
    #[arg(long, value_name = "P")]
    pub min_face_probability: Option<f64>,
}

impl FaceRule {
    pub fn decode_options(&self) -> DecodeOptions {
        DecodeOptions {
            faces_per_edge: self.faces_per_edge,
            min_face_probability: self.min_face_probability,
            ..DecodeOptions::default()
        }
    }
}

/// `--decode` with the threshold rule's options.
#[derive(Args)]
pub struct Decoding {
    /// How faces are chosen from the intervals: surface (the closer mesh)
    /// or threshold (the paper's rule).
    #[arg(
        long,
        value_enum,
        default_value = "surface",
        default_value_if("faces_per_edge", ArgPredicate::IsPresent, "threshold")
    )]
    pub decode: DecodeMode,
    #[command(flatten)]
    pub rule: FaceRule,
    /// Surface decoding: distances from a face to the input points in this
    /// share of the vertex spacing (0: the intervals alone, no points).
    #[arg(long, value_name = "S", default_value_t = SurfaceOptions::default().evidence_scale)]
    pub evidence_scale: f64,
    /// Surface decoding: faces among each vertex's N nearest vertices are
    /// candidates too (with the input points).
    #[arg(long, value_name = "N", default_value_t = SurfaceOptions::default().neighbour_edges)]
    pub neighbour_edges: usize,
    /// Surface decoding: the learned probability of a face counts as at
    /// least P (with the input points).
    #[arg(long, value_name = "P", default_value_t = SurfaceOptions::default().min_learned_probability)]
    pub min_learned_probability: f64,
}

impl Decoding {
    /// The surface decoding's options, or `None` for the threshold rule.
    pub fn surface_options(&self) -> Result<Option<SurfaceOptions>> {
        match self.decode {
            DecodeMode::Threshold => Ok(None),
            DecodeMode::Surface if self.rule.faces_per_edge.is_some() => bail!(
                "--faces-per-edge applies to --decode threshold; the surface decoding keeps at most two faces per edge"
            ),
            DecodeMode::Surface => Ok(Some(
                SurfaceOptions {
                    evidence_scale: self.evidence_scale,
                    neighbour_edges: self.neighbour_edges,
                    min_learned_probability: self.min_learned_probability,
                    ..SurfaceOptions::default()
                }
                .with_min_probability(self.rule.min_face_probability),
            )),
        }
    }
}
