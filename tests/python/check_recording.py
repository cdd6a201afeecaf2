"""Read a chair recording back with the stock rerun-sdk and compare it, tick by
tick, with the run's ticks.csv.

Usage: check_recording.py [--prefix] RECORDING.rrd TICKS.csv
Prints one line per compared signal and exits non-zero on any mismatch.
With --prefix (a recording cut short by a crash) only the ticks up to the last
recorded one are required, without gaps; the last tick is printed as
"last tick N".
"""

import csv
import math
import sys

import rerun.experimental as rx

# recording entity -> ticks.csv column (same units)
SIGNALS = {
    "/slope/estimate": "slope_est_deg",
    "/slope/true": "slope_deg",
    "/torque/motor/left": "cmd_tau_m_left_nm",
    "/torque/motor/right": "cmd_tau_m_right_nm",
    "/params/M": "m_hat_kg",
    "/params/K": "k_hat_nspm",
    "/params/mu_M": "mu_m_hat_kg",
    "/speed/estimate": "speed_est_mps",
}


def main(rrd: str, ticks_csv: str, prefix: bool) -> int:
    with open(ticks_csv, newline="") as f:
        rows = {int(r["tick"]): r for r in csv.DictReader(f)}
    store = rx.RrdReader(rrd).stream().collect()
    contents = list(SIGNALS)
    df = store.reader(index="tick", contents=contents).to_pandas()
    failures = 0
    for entity, column in SIGNALS.items():
        name = f"{entity}:Scalars:scalars"
        if name not in df.columns:
            print(f"FAIL {entity}: not in the recording (columns: {list(df.columns)})")
            failures += 1
            continue
        recorded = {}
        for tick, value in zip(df["tick"], df[name]):
            if value is not None and len(value) == 1:
                recorded[int(tick)] = float(value[0])
        expected = set(rows)
        if prefix:
            last = max(recorded, default=-1)
            print(f"last tick {last} {entity}")
            expected = {t for t in rows if t <= last}
        missing = sorted(expected - set(recorded))
        wrong = [
            t
            for t, r in rows.items()
            if t in recorded and not math.isclose(recorded[t], float(r[column]), rel_tol=1e-12, abs_tol=1e-12)
        ]
        status = "ok" if not missing and not wrong else "FAIL"
        print(f"{status} {entity} vs {column}: {len(recorded)} ticks recorded, {len(missing)} missing, {len(wrong)} differ")
        if wrong:
            t = wrong[0]
            print(f"    first difference at tick {t}: recording {recorded[t]!r}, ticks.csv {rows[t][column]}")
        if missing:
            print(f"    first missing tick {missing[0]}")
        failures += status == "FAIL"
    return 1 if failures else 0


if __name__ == "__main__":
    args = sys.argv[1:]
    prefix = "--prefix" in args
    args = [a for a in args if a != "--prefix"]
    if len(args) != 2:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(args[0], args[1], prefix))
