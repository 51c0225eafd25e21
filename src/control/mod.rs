//! The learning side, no physics: systems, forward diffusion, divergences,
//! the policy network and file, the reverse rollout, training and evaluation.

pub mod diffusion;
pub mod divergence;
mod epoch;
pub mod eval;
pub mod features;
pub mod fused;
pub mod network;
mod plateau;
pub mod policy;
pub mod problem;
pub mod provenance;
mod rollback;
pub mod rollout;
pub mod system;
pub mod train;
mod validation;
mod worker;
