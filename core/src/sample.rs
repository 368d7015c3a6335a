//! (placeholder: being written)

use core::fmt;

/// Errors of this module.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SampleError {
    /// Placeholder until the module lands.
    Unimplemented,
}

impl fmt::Display for SampleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("not implemented")
    }
}

impl core::error::Error for SampleError {}
