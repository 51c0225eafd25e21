//! Reads `.rrd` recordings back in Rust, with rerun's own decoder (the
//! `re_log_encoding` the `rerun` crate carries), so `cargo test` checks every
//! recording without Python. The checks mirror `tests/py/check_run_rrd.py`
//! and `tests/py/check_train_rrd.py` and take the same EXPECTED.json; CI runs
//! those too, as an independent client.

use rerun::external::arrow::array::{Array, AsArray};
use rerun::external::arrow::datatypes::{
    DataType, Float32Type, Float64Type, Int32Type, Int64Type, UInt32Type, UInt64Type,
};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::external::re_log_types::StoreInfo;
use rerun::log::{Chunk, LogMsg};
use rerun::StoreKind;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// A decoded recording: its store info and the recording store's chunks
/// (the blueprint store that shares the file is left out).
pub struct Recording {
    pub info: StoreInfo,
    pub chunks: Vec<Chunk>,
    /// The blueprint store's chunks (the viewer layout).
    pub blueprint: Vec<Chunk>,
}

impl Recording {
    /// Decode `path`; panics with the decoder's message if it is not a
    /// complete recording (what `rerun rrd verify` checks).
    pub fn read(path: &Path) -> Self {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut info = None;
        let mut chunks = Vec::new();
        let mut blueprint = Vec::new();
        let messages = DecoderApp::decode_eager(std::io::BufReader::new(file))
            .unwrap_or_else(|e| panic!("{}: not an rrd file: {e}", path.display()));
        for msg in messages {
            match msg.unwrap_or_else(|e| panic!("{}: decoding failed: {e}", path.display())) {
                LogMsg::SetStoreInfo(set) if set.info.store_id.kind() == StoreKind::Recording => {
                    info = Some(set.info)
                }
                LogMsg::ArrowMsg(store, msg) if store.kind() == StoreKind::Recording => chunks
                    .push(
                        Chunk::from_arrow_msg(&msg)
                            .unwrap_or_else(|e| panic!("{}: bad chunk: {e}", path.display())),
                    ),
                LogMsg::ArrowMsg(store, msg) if store.kind() == StoreKind::Blueprint => blueprint
                    .push(
                        Chunk::from_arrow_msg(&msg)
                            .unwrap_or_else(|e| panic!("{}: bad chunk: {e}", path.display())),
                    ),
                _ => {}
            }
        }
        // The decoder ends quietly on an empty or truncated file: a
        // recording must at least say what it is and hold data.
        let info = info.unwrap_or_else(|| panic!("{}: no recording store info", path.display()));
        assert!(!chunks.is_empty(), "{}: no data", path.display());
        Self {
            info,
            chunks,
            blueprint,
        }
    }

    /// Every entity path, component identifier and archetype name in both
    /// stores (what `rerun rrd stats` lists), for presence checks.
    pub fn names(&self) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        for chunk in self.chunks.iter().chain(&self.blueprint) {
            out.insert(chunk.entity_path().to_string());
            for (ident, column) in chunk.components().iter() {
                out.insert(ident.as_str().to_string());
                if let Some(a) = &column.descriptor.archetype {
                    out.insert(a.as_str().to_string());
                }
            }
        }
        out
    }

    /// Every entity path with data, e.g. `/world/husky_0`.
    pub fn entities(&self) -> BTreeSet<String> {
        self.chunks
            .iter()
            .map(|c| c.entity_path().to_string())
            .collect()
    }

    /// The non-null rows of `component` (e.g. `Transform3D:translation`) of
    /// `entity` on `timeline`, as (time, value) sorted by time; a value is a
    /// JSON array of the row's instances. Times are raw: ticks on a sequence
    /// timeline, nanoseconds on a duration one.
    pub fn rows(&self, entity: &str, component: &str, timeline: &str) -> Vec<(i64, Value)> {
        let mut out = Vec::new();
        for chunk in self
            .chunks
            .iter()
            .filter(|c| c.entity_path().to_string() == entity)
        {
            let Some((_, times)) = chunk
                .timelines()
                .iter()
                .find(|(name, _)| name.as_str() == timeline)
            else {
                continue;
            };
            let times = times.times_raw();
            for (ident, column) in chunk.components().iter() {
                if ident.as_str() != component {
                    continue;
                }
                let list = &column.list_array;
                for (row, &t) in times.iter().enumerate() {
                    if !list.is_null(row) {
                        out.push((t, json_of(list, row)));
                    }
                }
            }
        }
        out.sort_by_key(|(t, _)| *t);
        out
    }

    /// The rows of `component` of `entity` logged as static data (no
    /// timeline), each a JSON array of the row's instances.
    pub fn static_rows(&self, entity: &str, component: &str) -> Vec<Value> {
        let mut out = Vec::new();
        for chunk in self
            .chunks
            .iter()
            .filter(|c| c.entity_path().to_string() == entity && c.timelines().is_empty())
        {
            for (ident, column) in chunk.components().iter() {
                if ident.as_str() == component {
                    let list = &column.list_array;
                    out.extend(
                        (0..list.len())
                            .filter(|&r| !list.is_null(r))
                            .map(|r| json_of(list, r)),
                    );
                }
            }
        }
        out
    }
}

/// Element `i` of an arrow array as JSON (lists nest; numbers become f64).
fn json_of(a: &dyn Array, i: usize) -> Value {
    if a.is_null(i) {
        return Value::Null;
    }
    let num = |x: f64| serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number);
    let list = |v: &dyn Array| Value::Array((0..v.len()).map(|j| json_of(v, j)).collect());
    match a.data_type() {
        DataType::Float32 => num(a.as_primitive::<Float32Type>().value(i) as f64),
        DataType::Float64 => num(a.as_primitive::<Float64Type>().value(i)),
        DataType::Int32 => num(a.as_primitive::<Int32Type>().value(i) as f64),
        DataType::Int64 => num(a.as_primitive::<Int64Type>().value(i) as f64),
        DataType::UInt32 => num(a.as_primitive::<UInt32Type>().value(i) as f64),
        DataType::UInt64 => num(a.as_primitive::<UInt64Type>().value(i) as f64),
        DataType::Boolean => Value::Bool(a.as_boolean().value(i)),
        DataType::Utf8 => Value::String(a.as_string::<i32>().value(i).to_string()),
        DataType::List(_) => list(a.as_list::<i32>().value(i).as_ref()),
        DataType::LargeList(_) => list(a.as_list::<i64>().value(i).as_ref()),
        DataType::FixedSizeList(_, _) => list(a.as_fixed_size_list().value(i).as_ref()),
        other => Value::String(format!("<{other}>")),
    }
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// Collects checks the way the Python scripts print them.
#[derive(Default)]
struct Checks {
    lines: Vec<String>,
    failures: usize,
}

impl Checks {
    fn check(&mut self, ok: bool, what: String) {
        self.lines
            .push(format!("{} {what}", if ok { "ok  " } else { "FAIL" }));
        self.failures += usize::from(!ok);
    }

    fn finish(self, rrd: &Path) {
        assert!(
            self.failures == 0,
            "{}: {} check(s) failed:\n{}",
            rrd.display(),
            self.failures,
            self.lines.join("\n")
        );
    }
}

/// The checks of `check_run_rrd.py` on a run recording, against its
/// EXPECTED.json (see that script for the fields); panics listing failures.
pub fn assert_run(rrd: &Path, expected: &Path) {
    let exp: Value = serde_json::from_str(&std::fs::read_to_string(expected).unwrap()).unwrap();
    let rec = Recording::read(rrd);
    let mut c = Checks::default();
    let present = rec.entities();
    for ent in exp["entities"].as_array().unwrap() {
        let ent = ent.as_str().unwrap();
        c.check(present.contains(ent), format!("entity {ent} present"));
    }
    for ent in exp["absent"].as_array().into_iter().flatten() {
        let ent = ent.as_str().unwrap();
        c.check(!present.contains(ent), format!("entity {ent} absent"));
    }
    let control_ticks = exp["control_ticks"].as_u64().unwrap() as usize;
    let last_tick = exp["last_tick"].as_i64().unwrap();
    let rate = exp["control_rate_hz"].as_f64().unwrap();
    let tol = exp["position_tol_m"].as_f64().unwrap_or(1e-3);
    let robots: Vec<&str> = exp["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap())
        .collect();
    for name in &robots {
        let ent = format!("/world/{name}");
        let rows = rec.rows(&ent, "Transform3D:translation", "tick");
        let control = rows.iter().filter(|(t, _)| *t >= 1).count();
        c.check(
            control == control_ticks,
            format!("{name}: {control} logged control ticks, expected {control_ticks}"),
        );
        let distinct: BTreeSet<i64> = rows.iter().map(|(t, _)| *t).collect();
        c.check(
            distinct.len() == rows.len(),
            format!("{name}: one transform per tick ({} rows)", rows.len()),
        );
        let Some((tick, last)) = rows.last() else {
            c.check(false, format!("{name}: has transforms"));
            continue;
        };
        c.check(
            *tick == last_tick,
            format!("{name}: last tick {tick}, expected {last_tick}"),
        );
        let pos = f64s(&last[0]);
        let want = f64s(&exp["final_position"][*name]);
        let err = pos
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        c.check(
            pos.len() == 3 && err <= tol,
            format!("{name}: final position {pos:?} vs {want:?}: error {err:.2e} m <= {tol} m"),
        );
        let times = rec.rows(&ent, "Transform3D:translation", "sim_time");
        let t_max = times
            .iter()
            .map(|(t, _)| *t as f64 * 1e-9)
            .fold(f64::NEG_INFINITY, f64::max);
        c.check(
            (t_max - last_tick as f64 / rate).abs() < 1e-6,
            format!("{name}: last sim_time {t_max:.6} s = last_tick / rate"),
        );
    }
    if let Some(final_distance) = exp.get("final_distance") {
        let rows = rec.rows("/plots/distance", "Scalars:scalars", "tick");
        let n = rows.iter().filter(|(t, _)| *t >= 1).count();
        c.check(
            n == control_ticks,
            format!("plots/distance has one row per tick ({n})"),
        );
        let last = rows.last().map(|(_, v)| f64s(v)).unwrap_or_default();
        let want: Vec<f64> = robots
            .iter()
            .map(|r| final_distance[*r].as_f64().unwrap())
            .collect();
        let same =
            last.len() == want.len() && last.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9);
        c.check(
            same,
            format!("plots/distance last row {last:?} == {want:?}"),
        );
    }
    if let Some(reversals) = exp.get("speed_reversals") {
        let rows = rec.rows("/plots/speed_reversals", "Scalars:scalars", "tick");
        let last = rows.last().map(|(_, v)| f64s(v)).unwrap_or_default();
        let want: Vec<f64> = robots
            .iter()
            .map(|r| reversals[*r].as_f64().unwrap())
            .collect();
        c.check(
            rows.len() == control_ticks + 1 && last == want,
            format!(
                "plots/speed_reversals: {} rows, last {last:?} == the report's {want:?}",
                rows.len()
            ),
        );
    }
    // Plots whose last row is known (one row per tick, from tick 0).
    let finals = exp.get("final_scalars").and_then(Value::as_array);
    for plot_last in finals.into_iter().flatten() {
        let plot = plot_last["plot"].as_str().unwrap();
        let want = f64s(&plot_last["last"]);
        let rows = rec.rows(plot, "Scalars:scalars", "tick");
        let last = rows.last().map(|(_, v)| f64s(v)).unwrap_or_default();
        let same =
            last.len() == want.len() && last.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9);
        c.check(
            rows.len() == control_ticks + 1 && same,
            format!("{plot}: {} rows, last {last:?} == {want:?}", rows.len()),
        );
    }
    // The safety layers' 0/1 plots against the report's tick counts.
    let layers = exp.get("layer_ticks").and_then(Value::as_array);
    for layer in layers.into_iter().flatten() {
        let plot = layer["plot"].as_str().unwrap();
        let what = layer["what"].as_str().unwrap();
        let rows: Vec<Vec<f64>> = rec
            .rows(plot, "Scalars:scalars", "tick")
            .iter()
            .map(|(_, v)| f64s(v))
            .collect();
        c.check(
            rows.len() == control_ticks + 1,
            format!("{plot} has one row per tick ({})", rows.len()),
        );
        // The values the plot may take (default 0 and 1); it acted where
        // it is not 0.
        let levels = layer.get("levels").map_or(vec![0.0, 1.0], f64s);
        for (k, name) in robots.iter().enumerate() {
            let got = rows.iter().filter(|r| r.get(k) != Some(&0.0)).count() as u64;
            let known = rows
                .iter()
                .all(|r| matches!(r.get(k), Some(x) if levels.contains(x)));
            let want = layer["ticks"][*name].as_u64().unwrap();
            c.check(
                known && got == want,
                format!("{name}: the {what} acted on {got} ticks, the report says {want}"),
            );
        }
    }
    let strips: Vec<Value> = rec
        .rows("/world/trajectories", "LineStrips3D:strips", "tick")
        .into_iter()
        .map(|(_, v)| v)
        .collect();
    let n = robots.len();
    let shaped = strips.len() == control_ticks + 1
        && strips
            .iter()
            .all(|s| s.as_array().is_some_and(|a| a.len() == n));
    c.check(
        shaped,
        format!("trajectories: {} rows of {n} segments", strips.len()),
    );
    if shaped {
        // Segments chain: each row's start is the previous row's end.
        let chained =
            (1..strips.len()).all(|k| (0..n).all(|i| strips[k][i][0] == strips[k - 1][i][1]));
        c.check(chained, "trajectory segments form continuous paths".into());
    }
    if exp["kinematic"].as_bool().unwrap_or(false) {
        c.check(
            present.contains("/world/kinematic"),
            "kinematic ghost present".into(),
        );
    }
    c.finish(rrd);
}

/// The checks of `check_train_rrd.py` on a training recording.
pub fn assert_train(rrd: &Path, expected: &Path) {
    let exp: Value = serde_json::from_str(&std::fs::read_to_string(expected).unwrap()).unwrap();
    let rec = Recording::read(rrd);
    let mut c = Checks::default();
    let present = rec.entities();
    let clouds = exp["clouds"].as_object().unwrap();
    let mut wanted = vec![
        "/train/cost".to_string(),
        "/train/kl".into(),
        "/clouds".into(),
    ];
    for k in clouds.keys() {
        wanted.push(format!("/{k}/forward"));
        wanted.push(format!("/{k}/reverse"));
    }
    for ent in &wanted {
        c.check(present.contains(ent), format!("entity {ent} present"));
    }
    let cost = rec.rows("/train/cost", "Scalars:scalars", "epoch");
    let epochs: Vec<i64> = cost.iter().map(|(e, _)| *e).collect();
    let want_epochs: Vec<i64> = exp["epochs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_i64().unwrap())
        .collect();
    c.check(
        epochs == want_epochs,
        format!(
            "cost logged at epochs {:?}... ({})",
            &epochs[..epochs.len().min(5)],
            epochs.len()
        ),
    );
    if let Some((_, last)) = cost.last() {
        let got = f64s(last)[0];
        let want = exp["last_cost"].as_f64().unwrap();
        c.check(
            (got - want).abs() < 1e-12,
            format!("last cost {got} == {want}"),
        );
    }
    let kl = rec.rows("/train/kl", "Scalars:scalars", "epoch");
    let last = kl.last().map(|(_, v)| f64s(v)).unwrap_or_default();
    let want = f64s(&exp["last_kl"]);
    let same = !last.is_empty()
        && last.len() == want.len()
        && last.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-12);
    c.check(same, format!("last KL row {last:?} == {want:?}"));
    for (ent, want) in clouds {
        for side in ["forward", "reverse"] {
            let rows = rec.rows(&format!("/{ent}/{side}"), "Points3D:positions", "epoch");
            let Some((epoch, points)) = rows.last() else {
                c.check(false, format!("{ent}/{side} has points"));
                continue;
            };
            let want_epoch = want["epoch"].as_i64().unwrap();
            c.check(
                *epoch == want_epoch,
                format!("{ent}/{side} last logged at epoch {epoch}, expected {want_epoch}"),
            );
            let got: Vec<Vec<f64>> = points.as_array().unwrap().iter().map(f64s).collect();
            let expected: Vec<Vec<f64>> = want[side].as_array().unwrap().iter().map(f64s).collect();
            let ok = got.len() == expected.len()
                && got.iter().zip(&expected).all(|(p, q)| {
                    p.len() == q.len() && p.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-6)
                });
            c.check(ok, format!("{ent}/{side}: {} points match", got.len()));
        }
    }
    c.finish(rrd);
}
