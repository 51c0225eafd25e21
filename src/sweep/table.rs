//! The tables of a sweep: per variant, statistics of the final distances
//! over all robots of all seeds (physics and kinematic), as CSV, JSON and text.

use super::*;
use crate::report::{DistanceStats, DistributionMatch, DriveStats, Spread};

/// One row of the sweep table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantRow {
    /// The variant's values.
    pub assignment: Assignment,
    /// Runs (seeds) included.
    pub runs: usize,
    /// Robots included (runs × fleet size).
    pub robots: usize,
    /// Physics final distances.
    pub physics: DistanceStats,
    /// Kinematic-mode final distances.
    pub kinematic: DistanceStats,
    /// Fraction of robots that touched an obstacle (physics).
    #[serde(default)]
    pub touched_fraction: f64,
    /// How the robots drove (physics; `None` for run lists without the figures).
    #[serde(default)]
    pub drive: Option<DriveStats>,
    /// Robots that tipped over.
    #[serde(default)]
    pub tipped: usize,
    /// Robots that touched another robot.
    #[serde(default)]
    pub robots_touching_robots: usize,
    /// Robots whose command the separation layer changed.
    #[serde(default)]
    pub robots_separated: usize,
    /// The final positions of all runs pooled, against p_target (`None`
    /// for run lists without them).
    #[serde(default)]
    pub distribution: Option<DistributionMatch>,
}

/// The per-variant table of a run list.
pub fn table(runs: &SweepRuns) -> Vec<VariantRow> {
    let mut rows: Vec<VariantRow> = Vec::new();
    let n_variants = runs.runs.iter().map(|r| r.variant + 1).max().unwrap_or(0);
    for v in 0..n_variants {
        let of: Vec<&SweepRun> = runs.runs.iter().filter(|r| r.variant == v).collect();
        let Some(first) = of.first() else { continue };
        let phys: Vec<f64> = of
            .iter()
            .flat_map(|r| r.physics_m.iter().copied())
            .collect();
        let kin: Vec<f64> = of
            .iter()
            .flat_map(|r| r.kinematic_m.iter().copied())
            .collect();
        let touched = of
            .iter()
            .flat_map(|r| r.obstacle_contacts.iter())
            .filter(|&&c| c > 0)
            .count();
        let drive: Vec<_> = of.iter().flat_map(|r| r.drive.iter().copied()).collect();
        let fleet: Vec<_> = of.iter().flat_map(|r| r.fleet.iter().copied()).collect();
        let count = |f: fn(&RobotOutcome) -> bool| fleet.iter().filter(|o| f(o)).count();
        let finals: Vec<[f64; 2]> = fleet.iter().map(|o| o.final_xy_m).collect();
        let distribution = match first.target {
            Some(t) if fleet.len() == phys.len() => {
                DistributionMatch::of(&finals, t.mean_m, t.covariance_m2, first.seed)
            }
            _ => None,
        };
        rows.push(VariantRow {
            tipped: count(|o| o.tipped_over),
            robots_touching_robots: count(|o| o.robot_contacts > 0),
            robots_separated: count(|o| o.separation_ticks > 0),
            distribution,
            drive: (drive.len() == phys.len() && !drive.is_empty()).then(|| DriveStats::of(&drive)),
            touched_fraction: touched as f64 / phys.len().max(1) as f64,
            assignment: first.assignment.clone(),
            runs: of.len(),
            robots: phys.len(),
            physics: DistanceStats::of(&phys, first.success_radius_m),
            kinematic: DistanceStats::of(&kin, first.success_radius_m),
        });
    }
    rows
}

/// A variant's values as `field=value` text.
pub fn describe(a: &Assignment) -> String {
    if a.is_empty() {
        return "(scenario as is)".into();
    }
    a.iter()
        .map(|(f, v)| format!("{f}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The table as CSV.
pub fn table_csv(rows: &[VariantRow]) -> String {
    let mut s = String::from("variant,runs,robots,mean_m,median_m,p95_m,max_m,success_fraction,kin_mean_m,kin_median_m,kin_p95_m,kin_max_m,kin_success_fraction,touched_fraction,reversals_median,reversals_p95,backward_fraction_median,path_ratio_median,path_ratio_p95,time_to_success_median_s,robots_left_radius,robots_stuck,tipped,robots_touching_robots,robots_separated,energy_distance_m,energy_floor_p95_m\n");
    for r in rows {
        let (p, k) = (&r.physics, &r.kinematic);
        s.push_str(&format!(
            "\"{}\",{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{},{},{}\n",
            describe(&r.assignment),
            r.runs,
            r.robots,
            p.mean_m,
            p.median_m,
            p.p95_m,
            p.max_m,
            p.success_fraction,
            k.mean_m,
            k.median_m,
            k.p95_m,
            k.max_m,
            k.success_fraction,
            r.touched_fraction,
            match &r.drive {
                Some(d) => {
                    let f = |x: Option<f64>, digits: usize| {
                        x.map_or(String::new(), |v| format!("{v:.digits$}"))
                    };
                    format!(
                        "{},{},{},{},{},{},{},{}",
                        f(d.speed_reversals.map(|x| x.median), 1),
                        f(d.speed_reversals.map(|x| x.p95), 1),
                        f(d.backward_fraction.map(|x| x.median), 4),
                        f(d.path_ratio.map(|x| x.median), 4),
                        f(d.path_ratio.map(|x| x.p95), 4),
                        f(d.time_to_success_s.map(|x| x.median), 2),
                        d.robots_left_success_radius,
                        d.robots_stuck
                    )
                }
                None => ",,,,,,,".into(),
            },
            r.tipped,
            r.robots_touching_robots,
            r.robots_separated,
            r.distribution
                .map_or(",".into(), |m| format!("{:.4},{:.4}", m.energy_distance_m, m.floor_p95_m))
        ));
    }
    s
}

/// The table for a terminal.
pub fn table_text(rows: &[VariantRow]) -> String {
    let mut s = format!(
        "{:<40} {:>6} {:>7} {:>7} {:>7} {:>7} {:>6} {:>7} | {:>7} {:>7} {:>6} | {:>5} {:>5} {:>5} {:>6} {:>5} | {:>4} {:>5} {:>6} {:>6}\n",
        "variant",
        "robots",
        "mean",
        "median",
        "p95",
        "max",
        "succ",
        "touched",
        "k.mean",
        "k.med",
        "k.succ",
        "rev",
        "back",
        "path",
        "t_succ",
        "stuck",
        "tip",
        "touch",
        "E",
        "E.p95"
    );
    for r in rows {
        let (p, k) = (&r.physics, &r.kinematic);
        let drive = match &r.drive {
            Some(d) => {
                let f = |x: Option<Spread>, width: usize, digits: usize| {
                    x.map_or(format!("{:>width$}", "-"), |v| {
                        format!("{:>width$.digits$}", v.median)
                    })
                };
                format!(
                    "{} {} {} {} {:>5}",
                    f(d.speed_reversals, 5, 1),
                    f(d.backward_fraction, 5, 3),
                    f(d.path_ratio, 5, 2),
                    f(d.time_to_success_s, 6, 1),
                    d.robots_stuck
                )
            }
            None => format!("{:>5} {:>5} {:>5} {:>6} {:>5}", "-", "-", "-", "-", "-"),
        };
        s.push_str(&format!(
            "{:<40} {:>6} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>6.3} {:>7.3} | {:>7.3} {:>7.3} {:>6.3} | {drive} | {:>4} {:>5} {}\n",
            describe(&r.assignment),
            r.robots,
            p.mean_m,
            p.median_m,
            p.p95_m,
            p.max_m,
            p.success_fraction,
            r.touched_fraction,
            k.mean_m,
            k.median_m,
            k.success_fraction,
            r.tipped,
            r.robots_touching_robots,
            r.distribution.map_or(format!("{:>6} {:>6}", "-", "-"), |m| format!(
                "{:>6.3} {:>6.3}",
                m.energy_distance_m, m.floor_p95_m
            ))
        ));
    }
    s.push_str("drive (medians): rev = speed reversals per robot, back = fraction of ticks driven backwards, path = path length / straight line, t_succ = first entry into the success radius (s); stuck = robots held by the slide filter or the avoidance; tip = robots tipped over, touch = robots that touched another robot; E = energy distance of the pooled final positions to p_target (m), E.p95 = the 95th percentile of the same statistic for as many samples of p_target (at or below it: indistinguishable)\n");
    s
}
