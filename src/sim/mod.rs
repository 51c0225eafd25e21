//! The physics side: world, robots from URDF, drive mapping, closed-loop runner.

pub mod observe;
