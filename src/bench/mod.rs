//! `husky-sim bench`: measurements, kept out of the runtime modules (as
//! rapier keeps its `benchmarks3d/`). [`physics`] times physics steps and
//! whole runs, [`train`] a training epoch on both engines. Their scenario,
//! policy and config builders double as the fixtures the tests share.

pub mod physics;
pub mod train;
