//! The tables of a sweep: per variant, statistics of the final distances
//! over all robots of all seeds (physics and kinematic), as CSV, JSON and text.

use super::*;
use crate::report::DistanceStats;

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
        rows.push(VariantRow {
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
    let mut s = String::from("variant,runs,robots,mean_m,median_m,p95_m,max_m,success_fraction,kin_mean_m,kin_median_m,kin_p95_m,kin_max_m,kin_success_fraction,touched_fraction\n");
    for r in rows {
        let (p, k) = (&r.physics, &r.kinematic);
        s.push_str(&format!(
            "\"{}\",{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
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
            r.touched_fraction
        ));
    }
    s
}

/// The table for a terminal.
pub fn table_text(rows: &[VariantRow]) -> String {
    let mut s = format!(
        "{:<40} {:>6} {:>7} {:>7} {:>7} {:>7} {:>6} {:>7} | {:>7} {:>7} {:>6}\n",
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
        "k.succ"
    );
    for r in rows {
        let (p, k) = (&r.physics, &r.kinematic);
        s.push_str(&format!(
            "{:<40} {:>6} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>6.3} {:>7.3} | {:>7.3} {:>7.3} {:>6.3}\n",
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
            k.success_fraction
        ));
    }
    s
}
