//! The learning side: systems, forward diffusion, divergences, policy, training.

pub mod policy;
