//! `[avoidance]`: obstacle avoidance in the policy's stage (see
//! [`crate::sim::avoidance`]), on by default wherever there are obstacles.

use crate::config::RateFit;
use crate::config::Validator;
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// `[avoidance]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceConfig {
    /// Whether the layer is on (default: on exactly when the scenario has
    /// obstacles).
    pub enabled: Option<bool>,
    /// The band the robot's centre keeps out of: every obstacle's footprint
    /// grown by the robot's half diagonal (from the URDF's collision shapes)
    /// plus this, m (default: 0.6).
    pub margin_m: f64,
    /// How far outside the band a robot moving towards it starts to turn
    /// along it, m (default: 2.0).
    pub range_m: f64,
    /// The barrier's rate, 1/s (default: 1): a robot closes its distance d
    /// to the band at most at this rate times d.
    pub rate_hz: f64,
    /// A robot nearer the band than this, m, with the target behind it,
    /// follows the band's boundary (default: 1.0).
    pub follow_within_m: f64,
    /// The distance outside the band a following robot keeps, m (default: 0.3).
    pub follow_distance_m: f64,
    /// How strongly a following robot steers back to that distance, 1/m
    /// (default: 2).
    pub follow_gain: f64,
    /// Time constant of the turns, s (default: 0.25; at least one control
    /// period).
    pub turn_time_s: f64,
    /// A robot the layer delayed (a boundary followed, a command bent for
    /// at least 1 s) and left farther out than the policy's schedule has
    /// its robots at its clock re-enters the schedule at its distance
    /// ([`crate::sim::reentry`]; default: true).
    pub schedule_reentry: bool,
}

impl Default for AvoidanceConfig {
    fn default() -> Self {
        Self {
            enabled: None,
            margin_m: 0.6,
            range_m: 2.0,
            rate_hz: 1.0,
            follow_within_m: 1.0,
            follow_distance_m: 0.3,
            follow_gain: 2.0,
            turn_time_s: 0.25,
            schedule_reentry: true,
        }
    }
}

impl AvoidanceConfig {
    /// Whether the layer acts in a scenario that has obstacles or not.
    pub fn active(&self, has_obstacles: bool) -> bool {
        self.enabled.unwrap_or(has_obstacles)
    }

    /// Range checks; `control_rate_hz` bounds the turn time and the rate
    /// where the layer is `active` or they are not the defaults (see
    /// [`crate::config::Validator::fit_control_rate`]).
    pub(super) fn validate(&self, v: &Validator, control_rate_hz: f64, active: bool) -> Result<()> {
        v.non_negative("avoidance.margin_m", self.margin_m)?;
        v.positive("avoidance.range_m", self.range_m)?;
        v.positive("avoidance.rate_hz", self.rate_hz)?;
        v.non_negative("avoidance.follow_within_m", self.follow_within_m)?;
        v.non_negative("avoidance.follow_distance_m", self.follow_distance_m)?;
        v.non_negative("avoidance.follow_gain", self.follow_gain)?;
        v.positive("avoidance.turn_time_s", self.turn_time_s)?;
        for (field, value) in [
            ("avoidance.follow_within_m", self.follow_within_m),
            ("avoidance.follow_distance_m", self.follow_distance_m),
        ] {
            if value >= self.range_m {
                return Err(v.fail(
                    field,
                    format!(
                        "less than avoidance.range_m ({} m), found {value}",
                        self.range_m
                    ),
                ));
            }
        }
        let default = Self::default();
        v.fit_control_rate(
            "avoidance.turn_time_s",
            RateFit::AtLeastOnePeriod,
            active,
            (self.turn_time_s, default.turn_time_s),
            control_rate_hz,
        )?;
        v.fit_control_rate(
            "avoidance.rate_hz",
            RateFit::AtMostHalfRate,
            active,
            (self.rate_hz, default.rate_hz),
            control_rate_hz,
        )
    }
}
