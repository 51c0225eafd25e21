//! `husky-sim sweep`: run a scenario over seeds × variants (or merge shards),
//! then write `runs.json`, `sweep.csv`, `sweep.json` and `sweep.png`.

use crate::cli::SweepArgs;
use crate::error::{Error, Result};
use crate::plot::Series;
use crate::sweep::{
    merge, run_count, run_sweep, table, table_csv, table_text, Axis, Shard, SweepRuns, VariantRow,
    MAX_RUNS,
};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// A plot series that owns its label and points.
type OwnedSeries = (String, crate::plot::Rgb, Vec<(f64, f64)>);

/// Execute `husky-sim sweep`.
pub fn execute(args: &SweepArgs) -> Result<()> {
    crate::interrupt::install();
    if !args.merge.is_empty() {
        return execute_merge(args);
    }
    let scenario = args
        .scenario
        .as_ref()
        .expect("clap requires a scenario without --merge");
    let axes = args
        .set
        .iter()
        .map(|s| Axis::parse(s))
        .collect::<Result<Vec<_>>>()?;
    for (i, axis) in axes.iter().enumerate() {
        if axes[..i].iter().any(|a| a.field == axis.field) {
            return Err(Error::arg(
                "--set",
                &axis.field,
                "each field in one --set only (list its values there)",
            ));
        }
    }
    if args.seeds == 0 {
        return Err(Error::arg("--seeds", 0, "at least 1"));
    }
    if args.seeds > MAX_SEEDS {
        return Err(Error::arg(
            "--seeds",
            args.seeds,
            format!("at most {MAX_SEEDS} seeds per variant"),
        ));
    }
    let last_seed = args.first_seed.checked_add(args.seeds - 1).ok_or_else(|| {
        Error::arg(
            "--first-seed",
            args.first_seed,
            format!(
                "--first-seed + --seeds - 1 to fit in 64 bits (at most {} with --seeds {})",
                u64::MAX - (args.seeds - 1),
                args.seeds
            ),
        )
    })?;
    let seeds: Vec<u64> = (args.first_seed..=last_seed).collect();
    let total = run_count(&axes, seeds.len()).ok_or_else(|| {
        Error::arg(
            "--set",
            args.set.join(" "),
            format!(
                "at most {MAX_RUNS} runs (the --set value counts multiplied, times --seeds {})",
                seeds.len()
            ),
        )
    })?;
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard { index: 0, count: 1 },
    };
    let jobs = match args.jobs {
        Some(0) => return Err(Error::arg("--jobs", 0, "at least 1 worker thread")),
        Some(n) if n > MAX_JOBS => {
            return Err(Error::arg(
                "--jobs",
                n,
                format!("at most {MAX_JOBS} worker threads"),
            ))
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let stem = scenario
        .file_stem()
        .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(format!("sweep_{stem}")));
    crate::io::check_output_dir(&out, crate::io::Origin::Flag("--out"))?;
    let runs_name = if shard.count == 1 {
        "runs.json".to_string()
    } else {
        format!("runs-{}-of-{}.json", shard.index, shard.count)
    };
    let scenario_input = [(
        scenario.as_path(),
        format!("the scenario {}", scenario.display()),
    )];
    if shard.count == 1 {
        check_outputs(
            &out,
            &[&runs_name, TABLES[0], TABLES[1], TABLES[2]],
            &scenario_input,
        )?;
    } else {
        check_outputs(&out, &[&runs_name], &scenario_input)?;
        if shard.index >= total {
            return Err(Error::arg(
                "--shard",
                args.shard.as_deref().unwrap_or_default(),
                format!("a shard that holds runs: the sweep has only {total} runs"),
            ));
        }
    }
    let tty = std::io::stderr().is_terminal();
    let started = std::time::Instant::now();
    let outcome = run_sweep(scenario, &axes, &seeds, shard, jobs, |done, total| {
        if tty {
            eprint!("\rsweep: {done}/{total} runs");
        }
    })?;
    if tty {
        eprintln!();
    }
    let runs = outcome.runs;
    crate::outln!(
        "sweep: {} runs on {jobs} threads in {:.1} s",
        runs.runs.len(),
        started.elapsed().as_secs_f64()
    );
    let stopped_by = outcome.stopped_by;
    if runs.runs.is_empty() {
        if let Some(e) = stopped_by {
            // Nothing finished: an empty run list would only replace the
            // outputs of an earlier sweep into the same --out.
            eprintln!(
                "sweep: stopped before any run finished; nothing written to {}",
                out.display()
            );
            return Err(e);
        }
    }
    if shard.count == 1 {
        write_outputs(&out, &runs_name, &runs)?;
    } else {
        // Shards share one --out: each writes only its own run list; the
        // tables come from `--merge`, so no shard overwrites another's.
        let path = output_name(&out, &runs_name, &runs);
        write_runs(&path, &runs)?;
        crate::outln!(
            "shard {}/{}: run list -> {} (tables: husky-sim sweep --merge {}/runs-*-of-{}.json)",
            shard.index,
            shard.count,
            path.display(),
            out.display(),
            shard.count
        );
    }
    match stopped_by {
        None => Ok(()),
        Some(e) => {
            eprintln!(
                "sweep: stopped early: the {} runs that finished are written (marked incomplete)",
                runs.runs.len()
            );
            Err(e)
        }
    }
}

/// `husky-sim sweep --merge`: join shards' run lists, write the tables.
fn execute_merge(args: &SweepArgs) -> Result<()> {
    let parts = args
        .merge
        .iter()
        .map(|p| read_runs(p).map(|r| (p.clone(), r)))
        .collect::<Result<Vec<_>>>()?;
    let merged = merge(parts)?;
    if !merged.complete {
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
    crate::io::check_output_dir(&out, crate::io::Origin::Flag("--out"))?;
    let inputs: Vec<_> = args
        .merge
        .iter()
        .map(|p| (p.as_path(), format!("the run list {}", p.display())))
        .collect();
    check_outputs(
        &out,
        &["runs.json", TABLES[0], TABLES[1], TABLES[2]],
        &inputs,
    )?;
    write_outputs(&out, "runs.json", &merged)
}

/// Most seeds per variant (a run list of more would not fit in memory anyway).
const MAX_SEEDS: u64 = 1_000_000;
/// Most worker threads.
const MAX_JOBS: usize = 1024;
/// The table files a whole sweep writes beside its run list.
const TABLES: [&str; 3] = ["sweep.csv", "sweep.json", "sweep.png"];

/// Refuse, before any run, output names in `out` that are existing
/// directories or would replace one of the `inputs`.
fn check_outputs(out: &Path, names: &[&str], inputs: &[(&Path, String)]) -> Result<()> {
    let origin = crate::io::Origin::Flag("--out");
    let paths: Vec<PathBuf> = names.iter().map(|name| out.join(name)).collect();
    for path in &paths {
        crate::io::check_output_file(path, origin)?;
    }
    let outputs: Vec<_> = paths
        .iter()
        .map(|p| (p.as_path(), origin, p.display().to_string()))
        .collect();
    crate::io::check_distinct(inputs, &outputs)
}

/// Where output `file` of a sweep into `out` goes: under its incomplete
/// name (`runs.incomplete.json`, …) when the sweep stopped early, so that
/// it never replaces a complete sweep's.
fn output_name(out: &Path, file: &str, runs: &SweepRuns) -> PathBuf {
    let path = out.join(file);
    if runs.complete {
        path
    } else {
        crate::io::incomplete_name(&path)
    }
}

/// Write a run list (atomically).
fn write_runs(path: &Path, runs: &SweepRuns) -> Result<()> {
    let json = serde_json::to_string_pretty(runs).expect("plain data");
    crate::io::write_atomic(path, json.as_bytes())
}

/// Write the run list, `sweep.csv`, `sweep.json` and `sweep.png` into `out`
/// and print the table.
fn write_outputs(out: &Path, runs_name: &str, runs: &SweepRuns) -> Result<()> {
    let name = |file: &str| output_name(out, file, runs);
    // The run list first and on its own: it is the sweep's data, and the
    // tables and plot can be made again from it (`--merge`); those change
    // together.
    write_runs(&name(runs_name), runs)?;
    let rows = table(runs);
    crate::io::all_or_none(|| {
        crate::io::write_atomic(&name(TABLES[0]), table_csv(&rows).as_bytes())?;
        let json = serde_json::to_string_pretty(&rows).expect("plain data");
        crate::io::write_atomic(&name(TABLES[1]), json.as_bytes())?;
        if rows.is_empty() {
            Ok(())
        } else {
            plot(&name(TABLES[2]), runs, &rows)
        }
    })?;
    if !runs.complete {
        crate::outln!(
            "INCOMPLETE: {} of {} runs (written as runs.incomplete.json, sweep.incomplete.csv, ...)",
            runs.runs.len(),
            runs.total_runs
        );
    }
    crate::out!("{}", table_text(&rows));
    crate::outln!("tables and plot -> {}", out.display());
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
    runs.validate(path)?;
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
    let mut owned: Vec<OwnedSeries> = Vec::new();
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
