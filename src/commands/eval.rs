//! `husky-sim eval <policy>`: fresh test states from p_initial, a rollout, a
//! report (JSON + one line) and the sample-cloud plots.

use crate::cli::EvalArgs;
use crate::config::train::TrainConfig;
use crate::control::eval::{evaluate, EvalReport, EvalSummary};
use crate::control::policy::Policy;
use crate::error::{Error, Result};
use crate::geom::obstacles::ObstacleSpec;
use crate::plot::{Cloud, Outline};
use crate::report::Spread;
use serde::Serialize;
use std::path::Path;

/// Most test states of one evaluation (the kernel KL is M × M).
const MAX_EVAL_SAMPLES: usize = 100_000;

/// Most draws of one evaluation.
const MAX_DRAWS: usize = 64;

/// `eval.json`: the first draw's figures, and the spread over every draw.
#[derive(Debug, Serialize)]
struct EvalFile<'a> {
    #[serde(flatten)]
    first: &'a EvalSummary,
    draws: Draws,
}

/// The figures of every draw (seeds `seed`, `seed + 1`, …), and their spread.
#[derive(Debug, Serialize)]
struct Draws {
    seeds: Vec<u64>,
    final_divergence: Vec<f64>,
    mean_xy_distance: Vec<f64>,
    final_divergence_spread: Option<Spread>,
    mean_xy_distance_spread: Option<Spread>,
}

/// The evaluation summary `eval` (and `train`) write into their output
/// directory.
pub const EVAL_JSON: &str = "eval.json";
/// The figure of the test states [`write_figures`] writes.
pub const CLOUDS_PNG: &str = "clouds.png";

/// Execute `husky-sim eval`.
pub fn execute(args: &EvalArgs) -> Result<()> {
    if !(2..=MAX_EVAL_SAMPLES).contains(&args.samples) {
        return Err(Error::arg(
            "--samples",
            args.samples,
            format!("2 to {MAX_EVAL_SAMPLES} test states"),
        ));
    }
    let policy = Policy::load(&args.policy)?;
    let config = config_of(&policy, &args.policy)?;
    crate::io::check_output_dir(&args.out, crate::io::Origin::Flag("--out"))?;
    let outputs = [EVAL_JSON, CLOUDS_PNG].map(|name| args.out.join(name));
    crate::io::check_distinct(
        &[(
            args.policy.as_path(),
            format!("the policy {}", args.policy.display()),
        )],
        &outputs
            .iter()
            .map(|p| {
                (
                    p.as_path(),
                    crate::io::Origin::Flag("--out"),
                    p.display().to_string(),
                )
            })
            .collect::<Vec<_>>(),
    )?;
    if !(1..=MAX_DRAWS).contains(&args.draws) {
        return Err(Error::arg(
            "--draws",
            args.draws,
            format!("1 to {MAX_DRAWS} draws of test states"),
        ));
    }
    if args.seed.checked_add(args.draws as u64 - 1).is_none() {
        return Err(Error::arg(
            "--seed",
            args.seed,
            format!(
                "a seed whose {} draws (seeds seed, seed + 1, ...) fit in 64 bits",
                args.draws
            ),
        ));
    }
    let report = evaluate(&policy, &config, args.samples, args.seed)?;
    let mut draws = Draws {
        seeds: vec![args.seed],
        final_divergence: vec![report.summary.final_divergence],
        mean_xy_distance: vec![report.summary.mean_xy_distance],
        final_divergence_spread: None,
        mean_xy_distance_spread: None,
    };
    for k in 1..args.draws as u64 {
        let seed = args.seed + k;
        let other = evaluate(&policy, &config, args.samples, seed)?.summary;
        draws.seeds.push(seed);
        draws.final_divergence.push(other.final_divergence);
        draws.mean_xy_distance.push(other.mean_xy_distance);
    }
    draws.final_divergence_spread = Spread::of(&draws.final_divergence);
    draws.mean_xy_distance_spread = Spread::of(&draws.mean_xy_distance);
    let file = EvalFile {
        first: &report.summary,
        draws,
    };
    let json = serde_json::to_string_pretty(&file).expect("plain data");
    crate::io::all_or_none(|| {
        crate::io::write_atomic(&args.out.join(EVAL_JSON), json.as_bytes())?;
        write_figures(&args.out, &config, &report)
    })?;
    let s = &report.summary;
    crate::outln!(
        "{}: {} test states, final divergence {:.3} (target floor {:.3}), mean xy distance {:.3} (median {:.3}), final mean {:?}, final std {:?}, max |u| {:?}, trajectories leaving the free space {}, steered into an obstacle {}; report and plots -> {}",
        args.policy.display(),
        s.samples,
        s.final_divergence,
        s.target_floor_divergence,
        s.mean_xy_distance,
        s.median_xy_distance,
        round3(&s.final_mean),
        round3(&s.final_std),
        round3(&s.max_abs_control),
        s.trajectories_leaving_free_space,
        s.trajectories_hitting_obstacles,
        args.out.display()
    );
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.3}–{hi:.3}")
    };
    if file.draws.seeds.len() > 1 {
        crate::outln!(
            "  over {} draws (seeds {}–{}): final divergence {}, mean xy distance {}",
            file.draws.seeds.len(),
            file.draws.seeds[0],
            file.draws.seeds[file.draws.seeds.len() - 1],
            range(&file.draws.final_divergence),
            range(&file.draws.mean_xy_distance)
        );
    }
    Ok(())
}

fn round3(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 1000.0).round() / 1000.0).collect()
}

/// The training config stored in a policy's metadata.
pub fn config_of(policy: &Policy, path: &Path) -> Result<TrainConfig> {
    let config: TrainConfig =
        toml::from_str(&policy.meta.train_config_toml).map_err(|e| Error::Policy {
            path: path.to_path_buf(),
            message: format!("`meta.train_config_toml` is not a valid training config: {e}"),
        })?;
    config.validate(path)?;
    policy.check_stored_config(&config, path)?;
    Ok(config)
}

/// Planar outlines of the obstacles, for plots.
pub fn outlines(obstacles: &[ObstacleSpec]) -> Vec<Outline> {
    obstacles
        .iter()
        .map(|o| match o {
            ObstacleSpec::Ball { center, radius } => Outline::Circle {
                center: *center,
                radius: *radius,
            },
            ObstacleSpec::Cuboid {
                center,
                half_extents,
                yaw,
            } => {
                let (s, c) = yaw.sin_cos();
                let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
                Outline::Polygon(
                    corners
                        .iter()
                        .map(|(a, b)| {
                            let (x, y) = (a * half_extents[0], b * half_extents[1]);
                            [center[0] + c * x - s * y, center[1] + s * x + c * y]
                        })
                        .collect(),
                )
            }
            ObstacleSpec::ConvexPolygon { points } => Outline::Polygon(points.clone()),
        })
        .collect()
}

/// `clouds.png`: the initial test states and the final states beside p_target
/// samples, in the x–y plane (the paper's figures 1 and 4).
pub fn write_figures(dir: &Path, config: &TrainConfig, report: &EvalReport) -> Result<()> {
    write_clouds(&dir.join(CLOUDS_PNG), config, report)
}

/// The initial and final test states (and p_target samples) of `report`,
/// two panels, with the config's obstacles.
pub fn write_clouds(path: &Path, config: &TrainConfig, report: &EvalReport) -> Result<()> {
    let initial = report.initial.xy();
    let fin = report.final_states.xy();
    let target = report.target.xy();
    let x_range = (config.domain.low[0], config.domain.high[0]);
    let y_range = (config.domain.low[1], config.domain.high[1]);
    let panels = vec![
        (
            "t = 0: test states from p_initial",
            vec![Cloud {
                label: "initial",
                color: (31, 119, 180),
                points: &initial,
            }],
        ),
        (
            "t = T: controlled states and p_target",
            vec![
                Cloud {
                    label: "p_target samples",
                    color: (200, 200, 200),
                    points: &target,
                },
                Cloud {
                    label: "controlled",
                    color: (214, 39, 40),
                    points: &fin,
                },
            ],
        ),
    ];
    crate::plot::plot_cloud_panels(
        path,
        &panels,
        x_range,
        y_range,
        &outlines(&config.obstacles),
    )
}
