//! # husky-sim
//!
//! A physics-engine-in-the-loop runner for diffusion-trained robot policies.
//!
//! - [`control`]: the learning side, no physics. Control-affine systems, the
//!   forward (noising) process, the kernel KL divergence, the burn MLP policy and
//!   the paper's Algorithm 1 (reverse rollout + back-propagation through time).
//! - [`sim`]: the physics side. A rapier3d world with URDF-loaded Husky-like
//!   skid-steer robots and parry3d obstacles, driven in a closed loop by a
//!   [`control::policy::Policy`].
//! - [`record`]: rerun `.rrd` recordings of runs and trainings.
//!
//! `control` never imports `sim` and `sim` never imports the training code:
//! both meet only at the policy file ([`control::policy`]).
#![warn(missing_docs)]

/// `println!` that never panics: a closed stdout (`husky-sim run S | head -1`)
/// must not stop a command before it writes its outputs, so the line is
/// dropped instead.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// `print!` that never panics (see [`outln!`]).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

pub mod bench;
pub mod cli;
pub mod commands;
pub mod config;
pub mod control;
pub mod error;
pub mod geom;
pub mod interrupt;
pub mod io;
pub mod plot;
pub mod record;
pub mod report;
pub mod sim;
pub mod sweep;

pub use error::{Error, Result};
