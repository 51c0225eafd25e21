//! How a fleet that meets other robots is steered about the policy
//! (`policy.after_horizon`): the re-centring servo ([`crate::sim::recentre`])
//! or the slots ([`crate::sim::pack`]), one for the robots and one for
//! their kinematic twins, with the states the policy is shown.

use crate::config::scenario::{AfterHorizon, Scenario};
use crate::geom::obstacles::ObstacleField;
use crate::report::{CrowdMeta, SlotsMeta};
use crate::sim::pack::Packing;
use crate::sim::recentre::Recentring;
use crate::sim::separation::Footprint;

// One per run: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Layer {
    Recentre([Recentring; 2]),
    Pack([Packing; 2]),
}

/// The crowd's steering for `n` robots and their twins (rows beyond `n`).
pub struct CrowdSteering {
    layer: Layer,
    n: usize,
    /// The states the policy is shown this tick.
    seen: Vec<f64>,
}

impl CrowdSteering {
    /// The steering of scenario `sc` for `n` robots of planar `extent`
    /// ([`crate::sim::world::SimWorld::planar_extent`]) and `rows` rows
    /// with the twins, from the policy's horizon `horizon_s` (run s) on,
    /// within the speed and yaw-rate `limits`; `None` where
    /// `after_horizon` is neither `recentre` nor `pack`. `pack` re-centres
    /// where the target holds the fleet.
    pub fn of_scenario(
        sc: &Scenario,
        n: usize,
        rows: usize,
        extent: [f64; 4],
        horizon_s: f64,
        limits: [f64; 2],
    ) -> Option<Self> {
        let f = &sc.file;
        let after = f.policy.after_horizon_in(f.world.robot_collisions);
        if n == 0 || !matches!(after, AfterHorizon::Recentre | AfterHorizon::Pack) {
            return None;
        }
        let t = &f.target;
        let period = sc.control_dt();
        let margin = f.separation.margin_m;
        let packing = (after == AfterHorizon::Pack).then(|| {
            let reach = Footprint::of_extent(extent).reach();
            let specs: Vec<_> = f.obstacles.iter().map(|o| o.footprint()).collect();
            let grown = ObstacleField::grown(&specs, reach + margin);
            let (mean, cov) = (t.mean_m, t.covariance_m2);
            Packing::new(
                mean,
                cov,
                n,
                reach,
                margin,
                grown.as_ref(),
                horizon_s,
                period,
                limits,
            )
        });
        let layer = match packing.flatten() {
            Some(p) => Layer::Pack([p.clone(), p]),
            None => {
                let area = Footprint::of_extent(extent).packed_area_m2(margin);
                let servo = Recentring::new(t.mean_m, t.covariance_m2, n, area, horizon_s, period);
                Layer::Recentre([servo.clone(), servo])
            }
        };
        Some(Self {
            layer,
            n,
            seen: vec![0.0; rows * 3],
        })
    }

    /// The states (rows of x, y, θ) the policy is to see for `states` at
    /// the rows' policy `clocks`.
    pub fn shown(&mut self, clocks: &[f64], states: &[f64]) -> &[f64] {
        let n = self.n;
        let (robot_rows, twin_rows) = states.split_at(3 * n);
        let (robot_seen, twin_seen) = self.seen.split_at_mut(3 * n);
        let (robot_clocks, twin_clocks) = clocks.split_at(n);
        match &mut self.layer {
            Layer::Recentre([robots, twins]) => {
                robots.apply(robot_clocks, robot_rows, robot_seen);
                twins.apply(twin_clocks, twin_rows, twin_seen);
            }
            Layer::Pack([robots, twins]) => {
                robots.show(robot_clocks, robot_rows, robot_seen);
                twins.show(twin_clocks, twin_rows, twin_seen);
            }
        }
        &self.seen
    }

    /// The states [`Self::shown`] last gave the policy.
    pub fn last_shown(&self) -> &[f64] {
        &self.seen
    }

    /// Replace the policy's `controls` where the steering drives the rows
    /// itself (the slots' seek past the horizon).
    pub fn steer(&mut self, clocks: &[f64], states: &[f64], controls: &mut [f64]) {
        if let Layer::Pack([robots, twins]) = &mut self.layer {
            let n = self.n;
            let (robot_rows, twin_rows) = states.split_at(3 * n);
            let (robot_controls, twin_controls) = controls.split_at_mut(2 * n);
            robots.steer(&clocks[..n], robot_rows, robot_controls);
            twins.steer(&clocks[n..], twin_rows, twin_controls);
        }
    }

    /// The robots' re-centring offset (m), where the crowd is re-centred.
    pub fn recentre_offset(&self) -> Option<[f64; 2]> {
        match &self.layer {
            Layer::Recentre([robots, _]) => Some(robots.offset()),
            Layer::Pack(_) => None,
        }
    }

    /// Each robot's and each twin's slot (m), once assigned: where each
    /// is driven, for the separation layer's "in the way".
    pub fn goals(&self) -> Option<[&[[f64; 2]]; 2]> {
        match &self.layer {
            Layer::Recentre(_) => None,
            Layer::Pack([robots, twins]) => Some([robots.goals(), twins.goals()]),
        }
    }

    /// The robots' slots (m), where the fleet is packed into them.
    pub fn slots(&self) -> Option<&[[f64; 2]]> {
        match &self.layer {
            Layer::Recentre(_) => None,
            Layer::Pack([robots, _]) => Some(robots.slots()),
        }
    }

    /// What the steering did, for the report.
    pub fn summary(&self) -> CrowdMeta {
        match &self.layer {
            Layer::Recentre([robots, _]) => CrowdMeta {
                recentre_offset_m: Some(robots.offset()),
                slots: None,
            },
            Layer::Pack([robots, _]) => CrowdMeta {
                recentre_offset_m: None,
                slots: Some(SlotsMeta {
                    slots: robots.slots().to_vec(),
                    assigned: robots
                        .assignment()
                        .map(<[usize]>::to_vec)
                        .unwrap_or_default(),
                    spacing_m: robots.spacing_m(),
                }),
            },
        }
    }
}
