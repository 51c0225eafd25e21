//! The physics side: world, robots from URDF, drive mapping, closed-loop runner.
//!
//! - [`robot`]: a skid-steer robot model from URDF (rapier3d-urdf), instanced
//!   with impulse joints and wheel velocity motors.
//! - [`world`]: the rapier world: ground, parry3d obstacles, the fleet
//!   (split into worlds stepped in parallel where robots cannot touch).
//! - [`drive`]: (v, ω) → wheel speeds with saturation; the ideal unicycle.
//! - [`runner`]: the closed loop (one batched policy call per control tick),
//!   the kinematic mode beside it, observers, the report; [`setup`] builds
//!   what it runs, [`commander`] turns states into commands, [`events`]
//!   detects what happened each tick.
//! - [`avoidance`]: obstacle avoidance in the policy's stage: the field bent
//!   around the obstacles, a barrier, boundary following out of pockets (on
//!   where there are obstacles, `[avoidance]`).
//! - [`safety`]: the slide filter, the training model's obstacle contact on
//!   a unicycle (optional, `[safety]`).
//! - [`separation`]: the robot–robot safety layer, a control barrier function
//!   on every two footprints (on where robots collide, `[separation]`).
//! - [`doorways`]: where robots that can collide meet a narrow gap between
//!   obstacles, they take it one way at a time, nearest first.
//! - [`crowd`]: how a fleet that meets is steered about the policy:
//!   [`pack`], slots of a hexagonal lattice for a target too small for the
//!   fleet (`policy.after_horizon = "pack"`, the default with robot
//!   collisions), or [`recentre`], the fleet's centroid servoed onto the
//!   target mean after the policy's horizon.
//! - [`reentry`]: a robot the avoidance delayed re-enters the policy's
//!   schedule at its distance when its clock reaches the horizon.
//!
//! Only [`crate::control::policy::Policy`] is used from the learning side.

pub mod avoidance;
pub mod commander;
pub mod crowd;
pub mod doorways;
pub mod drive;
pub mod events;
pub mod observe;
pub mod pack;
pub mod recentre;
pub mod reentry;
pub mod robot;
pub mod runner;
pub mod safety;
pub mod separation;
pub mod setup;
pub mod world;
