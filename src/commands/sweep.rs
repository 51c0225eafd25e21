//! `husky-sim sweep`: run a scenario over seeds × variants (or merge shards),
//! then write `runs.json`, `sweep.csv`, `sweep.json` and `sweep.png`.

use crate::cli::SweepArgs;
use crate::error::{Error, Result};
use crate::plot::Series;
use crate::sweep::{
    merge, run_sweep, table, table_csv, table_text, Axis, Shard, SweepRuns, VariantRow,
};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Execute `husky-sim sweep`.
pub fn execute(args: &SweepArgs) -> Result<()> {
    crate::interrupt::install();
    let (runs, out, runs_name) = if args.merge.is_empty() {
        let scenario = args
            .scenario
            .as_ref()
            .expect("clap requires a scenario without --merge");
        let axes = args
            .set
            .iter()
            .map(|s| Axis::parse(s))
            .collect::<Result<Vec<_>>>()?;
        if args.seeds == 0 {
            return Err(Error::Runtime("--seeds must be at least 1".into()));
        }
        let seeds: Vec<u64> = (args.first_seed..args.first_seed + args.seeds).collect();
        let shard = match &args.shard {
            Some(s) => Shard::parse(s)?,
            None => Shard { index: 0, count: 1 },
        };
        let jobs = args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let stem = scenario
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(format!("sweep_{stem}")));
        let tty = std::io::stderr().is_terminal();
        let started = std::time::Instant::now();
        let runs = run_sweep(scenario, &axes, &seeds, shard, jobs, |done, total| {
            if tty {
                eprint!("\rsweep: {done}/{total} runs");
            }
        })?;
        if tty {
            eprintln!();
        }
        println!(
            "sweep: {} runs on {jobs} threads in {:.1} s",
            runs.runs.len(),
            started.elapsed().as_secs_f64()
        );
        let name = if shard.count == 1 {
            "runs.json".to_string()
        } else {
            format!("runs-{}-of-{}.json", shard.index, shard.count)
        };
        (runs, out, name)
    } else {
        let parts = args
            .merge
            .iter()
            .map(|p| read_runs(p).map(|r| (p.clone(), r)))
            .collect::<Result<Vec<_>>>()?;
        let merged = merge(parts)?;
        if merged.runs.len() != merged.total_runs {
            eprintln!(
                "sweep --merge: warning: {} of {} runs present (missing shards?)",
                merged.runs.len(),
                merged.total_runs
            );
        }
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join("sweep_merged"));
        (merged, out, "runs.json".to_string())
    };
    let json = serde_json::to_string_pretty(&runs).expect("plain data");
    crate::io::write_atomic(&out.join(runs_name), json.as_bytes())?;
    let rows = table(&runs);
    crate::io::write_atomic(&out.join("sweep.csv"), table_csv(&rows).as_bytes())?;
    let json = serde_json::to_string_pretty(&rows).expect("plain data");
    crate::io::write_atomic(&out.join("sweep.json"), json.as_bytes())?;
    plot(&out.join("sweep.png"), &runs, &rows)?;
    print!("{}", table_text(&rows));
    println!("tables and plot -> {}", out.display());
    Ok(())
}

fn read_runs(path: &Path) -> Result<SweepRuns> {
    let text = crate::io::read_to_string(path)?;
    let runs: SweepRuns = serde_json::from_str(&text).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        message: format!("not a sweep run list: {e}"),
    })?;
    if runs.format != crate::sweep::SWEEP_FORMAT {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            message: format!(
                "`format` is {:?}, expected {:?}",
                runs.format,
                crate::sweep::SWEEP_FORMAT
            ),
        });
    }
    Ok(runs)
}

/// Final distance (median and p95, physics; median, kinematic) against the
/// first swept parameter; one line per combination of the other parameters.
/// Without a numeric first axis the x axis is the variant index.
fn plot(path: &Path, runs: &SweepRuns, rows: &[VariantRow]) -> Result<()> {
    let numeric = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let x_of = |i: usize, r: &VariantRow| {
        r.assignment
            .first()
            .and_then(|(_, v)| numeric(v))
            .unwrap_or(i as f64)
    };
    let x_label = runs
        .axes
        .first()
        .map_or("variant".to_string(), |a| a.field.clone());
    let mut groups: Vec<(String, Vec<(usize, &VariantRow)>)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let rest = crate::sweep::describe(&r.assignment.iter().skip(1).cloned().collect());
        match groups.iter_mut().find(|(k, _)| *k == rest) {
            Some((_, g)) => g.push((i, r)),
            None => groups.push((rest, vec![(i, r)])),
        }
    }
    let palette = [
        (31, 119, 180),
        (214, 39, 40),
        (44, 160, 44),
        (148, 103, 189),
        (255, 127, 14),
    ];
    let mut owned: Vec<(String, (u8, u8, u8), Vec<(f64, f64)>)> = Vec::new();
    for (gi, (rest, g)) in groups.iter().enumerate() {
        let c = palette[gi % palette.len()];
        let suffix = if groups.len() > 1 {
            format!(" {rest}")
        } else {
            String::new()
        };
        owned.push((
            format!("median{suffix}"),
            c,
            g.iter()
                .map(|(i, r)| (x_of(*i, r), r.physics.median_m))
                .collect(),
        ));
        owned.push((
            format!("p95{suffix}"),
            (c.0 / 2, c.1 / 2, c.2 / 2),
            g.iter()
                .map(|(i, r)| (x_of(*i, r), r.physics.p95_m))
                .collect(),
        ));
        owned.push((
            format!("kinematic median{suffix}"),
            (180, 180, 180),
            g.iter()
                .map(|(i, r)| (x_of(*i, r), r.kinematic.median_m))
                .collect(),
        ));
    }
    let series: Vec<Series> = owned
        .iter()
        .map(|(label, color, points)| Series {
            label,
            color: *color,
            points,
        })
        .collect();
    crate::plot::plot_series(
        path,
        "final distance to the target",
        &x_label,
        "final distance (m)",
        &series,
        false,
    )
}
