//! The `nexus` binary end to end, in one test binary.

mod commands;
mod common;
mod generate;
mod prepare;
mod surface;
mod topology_models;
