"""Prints the tables of docs/BENCHMARKS.md ("Group division pipeline") from a criterion
run (target/criterion) and the JSON written by pipeline.py --json.

Usage: ``python3 summarize.py PYTHON_JSON [CRITERION_DIR]`` (standard library only).

Two sets of tables: wall-clock time (criterion's default measurement; Python's
time.perf_counter) and process CPU time (the bench's ``cpu/`` groups, stored in
``target/criterion/cpu_*``; Python's time.process_time). Rust columns: criterion's mean
estimate with its 95 % interval, and the fastest sample (per-iteration time of the
quickest of criterion's samples). Python: best of the repeats. The ratio is Python best /
Rust fastest sample (best against best).
"""

import json
import sys
from pathlib import Path


def rust(criterion, name):
    """(mean, low, high, fastest) in seconds, or None when the bench has not run."""
    new = criterion / name / "new"
    if not (new / "estimates.json").exists():
        return None
    mean = json.loads((new / "estimates.json").read_text())["mean"]
    sample = json.loads((new / "sample.json").read_text())
    fastest = min(t / i for t, i in zip(sample["times"], sample["iters"]))
    ns = 1e-9
    ci = mean["confidence_interval"]
    return mean["point_estimate"] * ns, ci["lower_bound"] * ns, ci["upper_bound"] * ns, fastest * ns


def human(seconds):
    for unit, scale in [("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)]:
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def row(label, r, py, key, limit):
    if r is None:
        rust_cells = "not run | not run"
    else:
        mean, low, high, fastest = r
        rust_cells = f"{human(mean)} [{human(low)}, {human(high)}] | {human(fastest)}"
    if py is None:
        py_cell, ratio = f"did not finish in {limit:g} s", f"> {limit / r[3]:.3g}x" if r else "n/a"
    else:
        py_cell = human(py[key])
        ratio = f"{py[key] / r[3]:.3g}x" if r else "n/a"
    return f"| {label} | {rust_cells} | {py_cell} | {ratio} |"


def tables(py, criterion, prefix, key):
    limit = py["limit_s"]
    header = "| {} | Rust mean [95 % CI] | Rust fastest sample | Python best | Python / Rust |\n|---|---|---|---|---|"
    print(header.format("vehicles"))
    for n, result in py["pipeline"].items():
        print(row(n, rust(criterion, f"{prefix}pipeline/{n}"), result, key, limit))
    print()
    print(header.format("stage, 8 vehicles"))
    for stage, result in py["stages_8"].items():
        name = "direct_influence_matrix" if stage == "direct_influence" else stage
        print(row(f"`{name}`", rust(criterion, f"{prefix}stages_8/{name}"), result, key, limit))
    print()
    print(header.format("Eq. 3 alone"))
    print(row("dense 16x16", rust(criterion, f"{prefix}cumulative/dense_16"), py["dense_16_cumulative"], key, limit))
    dp = py.get("dense_16_cumulative_numpy_dp")
    if dp:
        print(f"\nnumpy subset DP (not the plain pipeline) on the dense 16x16: {human(dp[key])}")
    print()


def main():
    py = json.loads(Path(sys.argv[1]).read_text())
    criterion = Path(sys.argv[2] if len(sys.argv) > 2 else "target/criterion")
    print("## Wall-clock time\n")
    tables(py, criterion, "", "seconds")
    print("## Process CPU time\n")
    tables(py, criterion, "cpu_", "cpu_seconds")  # criterion writes group "cpu/x" to "cpu_x"
    for name, e in py.get("extrapolated", {}).items():
        print(f"extrapolated {name}: {e['simple_paths']:.3e} paths x {human(py['seconds_per_path'])} = {e['seconds']:.3g} s")
    for c in py["checks"]:
        print(f"check {c['n']}: same groups {c['same_groups']}, cumulative max rel diff {c['cumulative_max_rel_diff']:.1e}, direct max abs diff {c['direct_max_abs_diff']:.1e}")


if __name__ == "__main__":
    main()
