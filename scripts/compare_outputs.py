#!/usr/bin/env python3
"""Compare the outputs of two `isph run` directories (or two trees of them).

    scripts/compare_outputs.py BEFORE AFTER

BEFORE and AFTER are run directories (holding summary.json), or directories whose
subdirectories are run directories, matched by name. For each run:

* frames/*.vtu, frames.pvd, picture.png and case.resolved.toml: byte-identical;
* summary.json: identical as JSON except its wall-clock fields (wall_seconds,
  steps_per_second);
* steps.csv and forces.csv: the same header and the same number of rows, every cell read
  back as the same f64 (Python's float() is correctly rounded, as Rust's parse is), so a
  change of number formatting alone passes;
* timings.csv (wall-clock seconds): the same header and the same steps.

Checkpoints are not compared (they hold the wall clock); tests/resume.rs covers them.
Exit status 0 when everything matches, 1 otherwise (each difference is printed).
"""

import csv
import json
import math
import sys
from pathlib import Path

WALL_CLOCK = {"wall_seconds", "steps_per_second"}


def same_float(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    # 0.0 and -0.0 compare equal but are different f64s.
    return a == b and math.copysign(1, a) == math.copysign(1, b)


def read_csv(path: Path):
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(c) for c in row] for row in rows[1:]]


def compare_csv(a: Path, b: Path, columns=None) -> list:
    ha, ra = read_csv(a)
    hb, rb = read_csv(b)
    if ha != hb:
        return [f"{b}: header {hb} != {ha}"]
    if len(ra) != len(rb):
        return [f"{b}: {len(rb)} rows != {len(ra)}"]
    cols = range(len(ha)) if columns is None else columns
    for k, (x, y) in enumerate(zip(ra, rb)):
        for c in cols:
            if not same_float(x[c], y[c]):
                return [f"{b}: row {k + 1} column {ha[c]}: {y[c]!r} != {x[c]!r}"]
    return []


def compare_run(a: Path, b: Path) -> list:
    errors = []
    files = ["frames.pvd", "picture.png", "case.resolved.toml"]
    frames = sorted(p.name for p in (a / "frames").glob("*.vtu"))
    if frames != sorted(p.name for p in (b / "frames").glob("*.vtu")):
        errors.append(f"{b}/frames: other frame files than {a}/frames")
    files += [f"frames/{f}" for f in frames]
    for f in files:
        if not (b / f).is_file() or (a / f).read_bytes() != (b / f).read_bytes():
            errors.append(f"{b / f}: differs from {a / f}")
    sa = json.loads((a / "summary.json").read_text())
    sb = json.loads((b / "summary.json").read_text())
    for key in sorted(set(sa) | set(sb)):
        if key not in WALL_CLOCK and sa.get(key) != sb.get(key):
            errors.append(f"{b}/summary.json: {key} = {sb.get(key)!r} != {sa.get(key)!r}")
    for f in ["steps.csv", "forces.csv"]:
        if (a / f).exists() or (b / f).exists():
            errors += compare_csv(a / f, b / f)
    errors += compare_csv(a / "timings.csv", b / "timings.csv", columns=[0])
    return errors


def runs(root: Path) -> dict:
    if (root / "summary.json").is_file():
        return {".": root}
    return {p.name: p for p in sorted(root.iterdir()) if (p / "summary.json").is_file()}


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    before, after = runs(Path(sys.argv[1])), runs(Path(sys.argv[2]))
    if not before:
        print(f"no runs in {sys.argv[1]}", file=sys.stderr)
        return 2
    failed = False
    for name in sorted(set(before) | set(after)):
        if name not in before or name not in after:
            print(f"{name}: only in {'BEFORE' if name in before else 'AFTER'}")
            failed = True
            continue
        errors = compare_run(before[name], after[name])
        print(f"{name}: {'same' if not errors else 'DIFFERENT'}")
        for e in errors:
            print(f"  {e}")
        failed |= bool(errors)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
