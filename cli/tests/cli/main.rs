//! The `nexus` binary end to end, in one test binary.

mod commands;
mod common;
mod prepare;
mod topology_models;
