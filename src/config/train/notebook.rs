//! [`TrainConfig::notebook_unicycle`]: the paper's notebook task as a config
//! built in code, the starting point of the tests' and benches' configs.

use super::*;

impl TrainConfig {
    /// The paper's notebook task, built in code: the unicycle on
    /// Ω = [-3, 3]³ to p_target = N(0, 0.3² I) with M = `samples`, σ = 1,
    /// T = 5 s, dt = 0.05 s, the kernel KL at N = 10 instances (δ = 0.3),
    /// an MLP of `hidden` widths without bounds, Adam at 0.01 for `epochs`.
    /// Tests and benches start from it and change the fields they study
    /// (the shipped configs are TOML: `scenarios/notebook.toml`).
    pub fn notebook_unicycle(name: &str, samples: usize, hidden: &[usize], epochs: usize) -> Self {
        Self {
            name: name.into(),
            seed: 0,
            system: "unicycle".into(),
            domain: DomainConfig {
                low: vec![-3.0; 3],
                high: vec![3.0; 3],
                angle_dims: Vec::new(),
            },
            target: TargetConfig {
                mean: vec![0.0; 3],
                std: vec![0.3; 3],
                uniform_dims: Vec::new(),
                correlation_xy: 0.0,
            },
            forward: ForwardConfig {
                samples,
                sigma: 1.0,
                schedule: NoiseSchedule::Constant,
                alpha: 0.0,
                std_rate: 0.0,
                sigma_min: 0.0,
                hold_s: 0.0,
                drift_k: 0.0,
                drift_center: None,
                horizon_s: 5.0,
                dt_s: 0.05,
                resample_every: 0,
                obstacle_margin: 0.0,
            },
            obstacles: Vec::new(),
            obstacles_from: None,
            cost: CostConfig {
                kind: CostKind::Kl,
                instances: 10,
                instance_weights: None,
                bandwidth: 0.3,
                relative_bandwidth: false,
                dims: None,
                obstacle_weight: 0.0,
                obstacle_clearance: 0.0,
                obstacle_contact: ObstacleContact::Slide,
                log_divergence: false,
                reverse_weight: 0.0,
                effort_weight: 0.0,
                turn_weight: 0.0,
                path_weight: 0.0,
                drive_ramp_epochs: 0,
                drive_floor: None,
                eval_bandwidth: None,
                self_weight: 1.0,
                angle_weight: 0.0,
            },
            policy: PolicyConfig {
                hidden: hidden.to_vec(),
                control_bounds: None,
                input_scaling: InputScaling::Domain,
                cos_sin_angles: false,
                target_frame: false,
                init_from: None,
            },
            optim: OptimConfig {
                epochs,
                learning_rate: 0.01,
                final_learning_rate: None,
                weight_decay: 0.0,
                grad_clip_norm: 0.0,
                adam_beta1: default_beta1(),
                adam_beta2: default_beta2(),
                engine: Engine::Auto,
                ema_decay: 0.0,
                validate_every: 0,
                plateau_epochs: default_plateau_epochs(),
                spike_rollback: 0.0,
                restarts: default_restarts(),
            },
            output: OutputConfig::default(),
        }
    }
}
