//! Test-only helpers shared by the space-rs test suites, used as a
//! dev-dependency only (never by a library or the CLI):
//!
//! - [`alloc`]: the counting global allocator of the no-allocation tests;
//! - [`fuzz`]: the fuzzers' seed and regression corpora as test inputs;
//! - [`urdf`]: the two-joint test arm of the URDF loader tests and fuzz seed.

pub mod alloc;
pub mod fuzz;
pub mod urdf;
