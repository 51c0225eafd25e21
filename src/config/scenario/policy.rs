//! `[policy]`: the policy file, its coordinate and time mapping, and what a
//! robot does after the policy's horizon.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// `[policy]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Policy file written by `husky-sim train`, relative to the scenario
    /// file's directory (default: `../assets/policies/husky.json`).
    pub file: PathBuf,
    /// Robot metres per policy length unit (default: 1.0, trained in metres). The
    /// policy sees `(x / s, y / s, θ)`; its speed becomes `v · s · k` (m/s).
    pub position_scale: f64,
    /// Policy seconds per robot second `k` (default: 1.0): the policy's time
    /// input is `t · k`, and its yaw rate becomes `ω · k`.
    pub time_scale: f64,
    /// What a robot does once its policy clock has passed the policy's
    /// horizon (default: `stop`, but `pack` where robots yield to each
    /// other: with robot collisions).
    pub after_horizon: Option<AfterHorizon>,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            file: PathBuf::from("../assets/policies/husky.json"),
            position_scale: 1.0,
            time_scale: 1.0,
            after_horizon: None,
        }
    }
}

impl PolicyConfig {
    /// `after_horizon`, or its default for a scenario with or without robot
    /// collisions: `pack`, robots that meet are given slots about a target
    /// too small for them (docs/fleets.md). A robot delayed by an
    /// obstacle needs no hold: its clock waits during the detour and it
    /// rejoins the schedule after it (`[avoidance] schedule_reentry`), and
    /// holding the field spreads the cloud (docs/obstacles.md).
    pub fn after_horizon_in(&self, robot_collisions: bool) -> AfterHorizon {
        self.after_horizon.unwrap_or(if robot_collisions {
            AfterHorizon::Pack
        } else {
            AfterHorizon::Stop
        })
    }
}

/// `policy.after_horizon`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum AfterHorizon {
    /// Command (0, 0): the reverse process the policy was trained as ends at
    /// its horizon, with the cloud at p_target; the field beyond it was
    /// never trained, and followed for longer it spreads the robots out.
    #[default]
    Stop,
    /// Keep the field of the horizon's last instant (before 2026-12-18).
    Hold,
    /// Keep the field of the horizon's last instant, shown positions
    /// shifted so that the fleet's centroid comes onto the target mean
    /// ([`crate::sim::recentre`]): a crowd packs around the target, not
    /// on the side its robots came from (the default with robot
    /// collisions on 2026-12-24, before `pack`; `hold` before).
    Recentre,
    /// Where the target is too small for the fleet, give each robot a
    /// slot of a hexagonal lattice about the target mean from the start:
    /// the policy drives it to the target shifted by its slot's offset, and
    /// after the horizon it drives onto its slot and parks
    /// ([`crate::sim::pack`]); where the target holds the fleet, as
    /// `recentre`. The default with robot collisions since 2026-12-24.
    Pack,
}
