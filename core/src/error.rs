//! The crate error: one variant per module, each wrapping that module's enum.

use core::fmt;

use crate::{
    flow::FlowError, mesh::MeshError, metrics::MetricsError, octree::OctreeError,
    orient::OrientError, sample::SampleError, topology::features::FeatureError,
    topology::TopologyError,
};

/// Any error of `nexus-core`. Its `Display` is the wrapped module error's.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// Mesh validation, normalization or quantization ([`crate::mesh`]).
    Mesh(MeshError),
    /// The octree codec or container ([`crate::octree`]).
    Octree(OctreeError),
    /// Topology decoding ([`crate::topology`]).
    Topology(TopologyError),
    /// Face orientation ([`crate::orient`]).
    Orient(OrientError),
    /// Surface, edge or farthest point sampling ([`crate::sample`]).
    Sample(SampleError),
    /// The metrics ([`crate::metrics`]).
    Metrics(MetricsError),
    /// The flow samplers' own checks ([`crate::flow`]).
    Flow(FlowError),
    /// The topology predictor's features ([`crate::topology::features`]).
    Features(FeatureError),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Mesh(e) => e.fmt(f),
            Error::Octree(e) => e.fmt(f),
            Error::Topology(e) => e.fmt(f),
            Error::Orient(e) => e.fmt(f),
            Error::Sample(e) => e.fmt(f),
            Error::Metrics(e) => e.fmt(f),
            Error::Flow(e) => e.fmt(f),
            Error::Features(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for Error {}

macro_rules! wrap {
    ($($variant:ident($ty:ty)),* $(,)?) => {$(
        impl From<$ty> for Error {
            fn from(e: $ty) -> Self {
                Error::$variant(e)
            }
        }
    )*};
}

wrap!(
    Mesh(MeshError),
    Octree(OctreeError),
    Topology(TopologyError),
    Orient(OrientError),
    Sample(SampleError),
    Metrics(MetricsError),
    Flow(FlowError),
    Features(FeatureError),
);
