#!/usr/bin/env python3
"""Read a husky-sim training recording back with the rerun 0.36 Python SDK.

usage: check_train_rrd.py RECORDING.rrd EXPECTED.json

EXPECTED.json:
  {
    "epochs": [0, 1, ...],                  # epochs logged with log_epoch
    "last_cost": c,                         # cost of the last epoch
    "last_kl": [k1, ..., kN],               # per-instance KL of the last epoch
    "clouds": {"clouds/instance_03": {"epoch": e, "forward": [[x,y,z],...], "reverse": [...]}}
                                            # the last cloud logged per instance
  }

Exits 1 if any check failed. Binds only 127.0.0.1.
"""

import json
import sys

import rerun as rr


def main() -> int:
    rrd, expected_path = sys.argv[1], sys.argv[2]
    with open(expected_path) as f:
        exp = json.load(f)
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            failures.append(what)

    def rows(ds, ent, comp):
        col = f"{ent}:{comp}"
        t = ds.filter_contents([ent]).reader(index="epoch").to_arrow_table()
        if col not in t.column_names:
            return None
        return sorted(
            (e, v) for e, v in zip(t.column("epoch").to_pylist(), t.column(col).to_pylist()) if e is not None and v is not None
        )

    with rr.server.Server(host="127.0.0.1", datasets={"train": [rrd]}) as server:
        ds = server.client().get_dataset("train")
        present = set(ds.schema().entity_paths())
        for ent in ["/train/cost", "/train/kl", "/clouds"] + ["/" + k + s for k in exp["clouds"] for s in ("/forward", "/reverse")]:
            check(ent in present, f"entity {ent} present")

        cost = rows(ds, "/train/cost", "Scalars:scalars") or []
        check([e for e, _ in cost] == exp["epochs"], f"cost logged at epochs {[e for e, _ in cost][:5]}... ({len(cost)})")
        if cost:
            check(abs(cost[-1][1][0] - exp["last_cost"]) < 1e-12, f"last cost {cost[-1][1][0]} == {exp['last_cost']}")
        kl = rows(ds, "/train/kl", "Scalars:scalars") or []
        if kl:
            last = kl[-1][1]
            check(
                len(last) == len(exp["last_kl"]) and all(abs(a - b) < 1e-12 for a, b in zip(last, exp["last_kl"])),
                f"last KL row {last} == {exp['last_kl']}",
            )
        else:
            check(False, "KL rows present")

        for ent, want in exp["clouds"].items():
            for side in ("forward", "reverse"):
                r = rows(ds, f"/{ent}/{side}", "Points3D:positions")
                if not r:
                    check(False, f"{ent}/{side} has points")
                    continue
                e, pts = r[-1]
                check(e == want["epoch"], f"{ent}/{side} last logged at epoch {e}, expected {want['epoch']}")
                ok = len(pts) == len(want[side]) and all(
                    abs(a - b) < 1e-6 for p, q in zip(pts, want[side]) for a, b in zip(p, q)
                )
                check(ok, f"{ent}/{side}: {len(pts)} points match")

    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
