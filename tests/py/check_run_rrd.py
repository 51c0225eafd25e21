#!/usr/bin/env python3
"""Read a husky-sim run recording back with the rerun 0.36 Python SDK and
check it against what the Rust side says it logged.

usage: check_run_rrd.py RECORDING.rrd EXPECTED.json

EXPECTED.json:
  {
    "robots": ["husky_0", ...],
    "final_position": {"husky_0": [x, y, z], ...},   # last logged base translation (m)
    "final_distance": {"husky_0": d, ...},            # optional: last plots/distance values
    "control_ticks": T,          # rows with tick >= 1
    "last_tick": T,
    "control_rate_hz": f,
    "kinematic": true,           # whether world/kinematic is expected
    "entities": ["/world", ...], # paths that must be present
    "absent": ["/plots/...", ...], # optional: paths that must not be
    "position_tol_m": 0.001,     # optional, default 1 mm
    "final_scalars": [{"plot": "/plots/recentre_offset", "last": [x, y]}],
                 # optional: plots with one row per tick from tick 0, and their last row
    "layer_ticks": [{"plot": "/plots/separation", "what": "...", "ticks": {"husky_0": k, ...}}]
                 # optional: per safety layer, the ticks its plot is not 0; the
                 # plot takes only the values in "levels" (default [0, 1])
  }

Prints one line per check and exits 1 if any failed. Binds only 127.0.0.1.
"""

import json
import math
import sys

import rerun as rr


def main() -> int:
    rrd, expected_path = sys.argv[1], sys.argv[2]
    with open(expected_path) as f:
        exp = json.load(f)
    tol = float(exp.get("position_tol_m", 1e-3))
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            failures.append(what)

    with rr.server.Server(host="127.0.0.1", datasets={"run": [rrd]}) as server:
        ds = server.client().get_dataset("run")
        present = set(ds.schema().entity_paths())
        for ent in exp["entities"]:
            check(ent in present, f"entity {ent} present")
        for ent in exp.get("absent", []):
            check(ent not in present, f"entity {ent} absent")

        rate = float(exp["control_rate_hz"])
        for name in exp["robots"]:
            ent = f"/world/{name}"
            col = f"{ent}:Transform3D:translation"
            table = ds.filter_contents([ent]).reader(index="tick").to_arrow_table()
            if col not in table.column_names:
                check(False, f"{col} column exists")
                continue
            ticks = table.column("tick").to_pylist()
            rows = [
                (t, v)
                for t, v in zip(ticks, table.column(col).to_pylist())
                if t is not None and v is not None
            ]
            rows.sort(key=lambda r: r[0])
            control = [t for t, _ in rows if t >= 1]
            check(
                len(control) == exp["control_ticks"],
                f"{name}: {len(control)} logged control ticks, expected {exp['control_ticks']}",
            )
            check(
                len(set(t for t, _ in rows)) == len(rows),
                f"{name}: one transform per tick ({len(rows)} rows)",
            )
            if not rows:
                check(False, f"{name}: has transforms")
                continue
            last_tick, last = rows[-1]
            check(last_tick == exp["last_tick"], f"{name}: last tick {last_tick}, expected {exp['last_tick']}")
            pos = last[0]
            want = exp["final_position"][name]
            err = math.dist(pos, want)
            check(err <= tol, f"{name}: final position {pos} vs {want}: error {err:.2e} m <= {tol} m")

            # sim_time of the last row is tick / rate.
            t2 = ds.filter_contents([ent]).reader(index="sim_time").to_arrow_table()
            times = [
                (x.total_seconds() if hasattr(x, "total_seconds") else float(x) * 1e-9)
                for x in t2.column("sim_time").to_pylist()
                if x is not None
            ]
            check(
                abs(max(times) - exp["last_tick"] / rate) < 1e-6,
                f"{name}: last sim_time {max(times):.6f} s = last_tick / rate",
            )

        def scalar_rows(ent):
            """(tick, values) of a Scalars entity, by tick."""
            col = f"{ent}:Scalars:scalars"
            table = ds.filter_contents([ent]).reader(index="tick").to_arrow_table()
            return sorted(
                (t, v)
                for t, v in zip(table.column("tick").to_pylist(), table.column(col).to_pylist())
                if t is not None and v is not None
            )

        if "final_distance" in exp:
            rows = scalar_rows("/plots/distance")
            check(len([t for t, _ in rows if t >= 1]) == exp["control_ticks"], "plots/distance has one row per tick")
            last = rows[-1][1]
            want = [exp["final_distance"][n] for n in exp["robots"]]
            check(
                len(last) == len(want) and all(abs(a - b) < 1e-9 for a, b in zip(last, want)),
                f"plots/distance last row {last} == {want}",
            )

        for plot_last in exp.get("final_scalars", []):
            ent = plot_last["plot"]
            rows = scalar_rows(ent)
            want = [float(x) for x in plot_last["last"]]
            last = rows[-1][1] if rows else []
            check(
                len(rows) == exp["control_ticks"] + 1
                and len(last) == len(want)
                and all(abs(a - b) < 1e-9 for a, b in zip(last, want)),
                f"{ent}: {len(rows)} rows, last {last} == {want}",
            )

        for layer in exp.get("layer_ticks", []):
            ent = layer["plot"]
            rows = [v for _, v in scalar_rows(ent)]
            check(len(rows) == exp["control_ticks"] + 1, f"{ent} has one row per tick ({len(rows)})")
            levels = [float(x) for x in layer.get("levels", [0, 1])]
            for k, name in enumerate(exp["robots"]):
                got = sum(1 for row in rows if row[k] != 0.0)
                known = all(row[k] in levels for row in rows)
                want = layer["ticks"][name]
                check(
                    known and got == want,
                    f"{name}: the {layer['what']} acted on {got} ticks (values in {levels}: {known}), the report says {want}",
                )

        ent = "/world/trajectories"
        col = f"{ent}:LineStrips3D:strips"
        table = ds.filter_contents([ent]).reader(index="tick").to_arrow_table()
        if col in table.column_names:
            strips = [v for v in table.column(col).to_pylist() if v is not None]
            n = len(exp["robots"])
            check(
                len(strips) == exp["control_ticks"] + 1 and all(len(s) == n for s in strips),
                f"trajectories: {len(strips)} rows of {n} segments",
            )
            # Segments chain: each row's start is the previous row's end.
            chained = all(
                strips[k][i][0] == strips[k - 1][i][1] for k in range(1, len(strips)) for i in range(n)
            )
            check(chained, "trajectory segments form continuous paths")
        else:
            check(False, f"{col} column exists")

        if exp.get("kinematic", False):
            check("/world/kinematic" in present, "kinematic ghost present")

    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
