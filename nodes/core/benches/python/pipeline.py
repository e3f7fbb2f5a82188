"""The group division pipeline written plainly in Python, timed on the benchmark scenes.

The Python baseline of docs/BENCHMARKS.md ("Group division pipeline"). Same stages and
rules as ``v2x_core::grouping::divide_groups`` with default options:

1. Eq. 2 with numpy, the literal formula and the degenerate-case rules of
   nodes/core/src/influence.rs (zero relative speed or coincident positions -> 0,
   standing influenced vehicle -> side factor 1/2, Heaviside, zero diagonal).
2. Eq. 3: ``A' = A / max(A)``, then per source the sum over networkx
   ``all_simple_paths`` of the edge products. As in nodes/core/src/cumulative.rs, a
   source that reaches more than ``EXACT_LIMIT`` (16) vehicles is summed over paths of at
   most ``MAX_PATH_LEN`` (6) edges (networkx ``cutoff``); otherwise the sum is exact.
3. motifcluster 0.2.3 ``build_motif_adjacency_matrix(F, "Ms", "func", "mean", "dense")``
   (v2x_core::motif::DEFAULT_MOTIF / DEFAULT_MOTIF_TYPE / DEFAULT_WEIGHTING).
4. Vehicles with zero motif degree form their own groups; on the rest, the eigenvectors
   of ``D^-1 M`` (random-walk Laplacian ``I - D^-1 M``, smallest eigenvalues first) via
   the symmetric ``D^-1/2 M D^-1/2``; scikit-learn ``KMeans(k, init="k-means++",
   n_init=8, random_state=0)`` and ``silhouette_score`` for k = 2..min(m - 1, 8); best
   silhouette wins, one group per connected component when no k is valid (m <= 2, or
   every k collapsed to one cluster) or the best silhouette is negative.

Every run happens in a child process with a wall-clock limit (default 60 s), since exact
path enumeration explodes. A job that does not finish is reported as such; where every
source is summed exactly, the script also extrapolates its time as (number of simple
paths, counted by a numpy subset DP) x (measured CPU time per path of the enumeration on
the 8-vehicle scene), labelled "extrapolated". BLAS/OpenMP run on one thread, as Rust does.
Times are the best of the repeats, in wall-clock and in process CPU time.

Usage (from the repository root, in a venv with numpy, networkx, scikit-learn and
motifcluster 0.2.3)::

    python nodes/core/benches/python/pipeline.py --v2x target/release/v2x

``--v2x`` (optional) names the v2x binary; the script then checks that Python and Rust
give the same cumulative matrix and the same groups. ``--json FILE`` writes the results.
"""

import os

# One thread everywhere, like the Rust benchmark (set before numpy/scikit-learn load).
for _var in ["OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"]:
    os.environ.setdefault(_var, "1")

import argparse
import gc
import json
import math
import multiprocessing as mp
import platform
import subprocess
import sys
import time
import timeit
from pathlib import Path

import motifcluster
import networkx as nx
import numpy as np
import scipy
import scipy.sparse.csgraph
import sklearn
from motifcluster.motifadjacency import build_motif_adjacency_matrix
from sklearn.cluster import KMeans
from sklearn.metrics import silhouette_score

DATA = Path(__file__).resolve().parent.parent / "data"
SCENES = [4, 8, 16, 32]
EPS = 1e-9  # v2x_core::influence::EPS
EXACT_LIMIT = 16  # CumulativeOptions::default().exact_limit
MAX_PATH_LEN = 6  # CumulativeOptions::default().max_path_len
MAX_GROUPS = 8  # ClusterOptions::default().max_groups
RESTARTS = 8  # ClusterOptions::default().restarts
MIN_SILHOUETTE = 0.0  # ClusterOptions::default().min_silhouette


def load_scene(n):
    vehicles = json.loads((DATA / f"scene_{n}.json").read_text())["vehicles"]
    ids = [v["id"] for v in vehicles]
    pos = np.array([[v["x"], v["y"]] for v in vehicles], dtype=float)
    vel = np.array([[v["vx"], v["vy"]] for v in vehicles], dtype=float)
    return ids, pos, vel


def load_dense():
    return np.array(json.loads((DATA / "dense_16.json").read_text())["adj"], dtype=float)


# ---------------------------------------------------------------- Eq. 2
def direct_influence(pos, vel):
    """A[i, j]: influence of i on j (row = influencing)."""
    dx = pos[None, :, :] - pos[:, None, :]  # p_j - p_i
    dv = vel[:, None, :] - vel[None, :, :]  # v_i - v_j
    dist2 = np.einsum("ijk,ijk->ij", dx, dx)
    dist = np.sqrt(dist2)
    rel_speed = np.linalg.norm(dv, axis=2)
    valid = (dist >= EPS) & (rel_speed >= EPS)
    safe_dist2 = np.where(valid, dist2, 1.0)
    f0 = np.where(valid, np.einsum("ijk,ijk->ij", dv, dx) / safe_dist2, 0.0)
    speed_j = np.linalg.norm(vel, axis=1)[None, :]
    has_heading = speed_j >= EPS
    denom = np.where(has_heading & valid, speed_j * dist, 1.0)
    cos = np.clip(np.einsum("jk,ijk->ij", vel, dx) / denom, -1.0, 1.0)
    factor = np.where(has_heading, np.sqrt(np.maximum(1.0 - cos * cos, 0.0)) / 2.0, 0.5)
    a = np.where(f0 > 0.0, f0 * factor, 0.0)
    np.fill_diagonal(a, 0.0)
    return a


# ---------------------------------------------------------------- Eq. 3
def normalize(a):
    top = a.max(initial=0.0)
    return a / top if top > 0.0 else a.copy()


def cumulative_influence(a, exact_limit=EXACT_LIMIT, max_path_len=MAX_PATH_LEN):
    """(A', F, exact): F[i, j] sums edge products over the simple paths i -> j."""
    w = normalize(a)
    np.fill_diagonal(w, 0.0)
    graph = nx.from_numpy_array(w, create_using=nx.DiGraph)
    f = np.zeros_like(w)
    exact = True
    for source in graph.nodes:
        reach = nx.descendants(graph, source)
        if not reach:
            continue
        cutoff = None
        if len(reach) > exact_limit:
            exact, cutoff = False, max_path_len
        for path in nx.all_simple_paths(graph, source, reach, cutoff=cutoff):
            f[source, path[-1]] += math.prod(w[u, v] for u, v in zip(path, path[1:]))
    return w, f, exact


def subset_dp(w, source):
    """Row `source` of the simple-path sum by dynamic programming over vertex subsets,
    vectorised with numpy (the algorithm of nodes/core/src/cumulative.rs). With a 0/1
    matrix it counts the simple paths; used only to extrapolate what enumeration costs."""
    reach = sorted(nx.descendants(nx.from_numpy_array(w, create_using=nx.DiGraph), source))
    m = len(reach)
    row = np.zeros(w.shape[0])
    if m == 0:
        return row
    local = w[np.ix_(reach, reach)]
    masks = np.arange(1 << m)
    popcount = np.array([bin(x).count("1") for x in range(1 << m)])
    dp = np.zeros((1 << m, m))
    dp[1 << np.arange(m), np.arange(m)] = w[source, reach]
    for size in range(1, m):
        layer = masks[popcount == size]
        grown = dp[layer] @ local  # grown[t, u]: paths through layer[t], one edge on to u
        for u in range(m):
            free = (layer & (1 << u)) == 0
            dp[layer[free] | (1 << u), u] += grown[free, u]
    row[reach] = dp.sum(axis=0)
    return row


def count_simple_paths(a):
    """Number of simple paths (at least one edge) over the positive entries of `a`."""
    ones = (a > 0.0).astype(float)
    np.fill_diagonal(ones, 0.0)
    return int(round(sum(subset_dp(ones, s).sum() for s in range(a.shape[0]))))


# ---------------------------------------------------------------- Eq. 4
def motif_adjacency(f):
    return build_motif_adjacency_matrix(f, "Ms", "func", "mean", "dense").toarray()


# ---------------------------------------------------------------- groups
def canonical(labels):
    seen = {}
    return [seen.setdefault(label, len(seen)) for label in labels]


def cluster(mam):
    """Group label per vehicle, numbered by first appearance."""
    n = mam.shape[0]
    off = mam - np.diag(np.diag(mam))
    active = np.flatnonzero(off.sum(axis=1) > 0.0)
    sub = off[np.ix_(active, active)]
    m = len(active)
    _, components = scipy.sparse.csgraph.connected_components(sub > 0.0, directed=False)
    sub_labels = list(components)
    k_max = min(MAX_GROUPS, m - 1)
    if k_max >= 2:
        inv_sqrt = 1.0 / np.sqrt(sub.sum(axis=1))
        values, vectors = np.linalg.eigh(inv_sqrt[:, None] * sub * inv_sqrt[None, :])
        embedding = inv_sqrt[:, None] * vectors[:, np.argsort(-values, kind="stable")]
        best = None
        for k in range(2, k_max + 1):
            points = embedding[:, :k]
            labels = KMeans(k, init="k-means++", n_init=RESTARTS, random_state=0).fit_predict(points)
            if 2 <= len(set(labels)) <= m - 1:
                score = silhouette_score(points, labels)
                if best is None or score > best[0]:
                    best = (score, labels)
        if best is not None and best[0] >= MIN_SILHOUETTE:
            sub_labels = list(best[1])
    raw = [None] * n
    for a, v in enumerate(active):
        raw[v] = ("spectral", sub_labels[a])
    for v in range(n):
        if raw[v] is None:
            raw[v] = ("alone", v)
    return canonical(raw)


def divide_groups(ids, pos, vel):
    a = direct_influence(pos, vel)
    _, f, _ = cumulative_influence(a)
    labels = cluster(motif_adjacency(f))
    groups = [[] for _ in range(max(labels, default=-1) + 1)]
    for vid, label in zip(ids, labels):
        groups[label].append(vid)
    return groups


# ---------------------------------------------------------------- timing
def best_time(fn, repeat, budget):
    """Best seconds per call over `repeat` batches, in wall-clock and in process CPU time
    (time.process_time: the time other processes held the core left out), and the calls
    per batch (timeit's autorange: batches of >= 0.2 s). Garbage collection is off while
    timing, as in timeit."""
    number, _ = timeit.Timer(fn).autorange()
    start = time.perf_counter()
    best_wall = best_cpu = math.inf
    for _ in range(repeat):
        gc_was_enabled = gc.isenabled()
        gc.disable()
        wall, cpu = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if gc_was_enabled:
            gc.enable()
        best_wall, best_cpu = min(best_wall, wall / number), min(best_cpu, cpu / number)
        if time.perf_counter() - start > budget:
            break
    return best_wall, best_cpu, number


def _child(job, repeat, budget, queue):
    kind, arg = job
    if kind == "pipeline":
        ids, pos, vel = load_scene(arg)
        fn = lambda: divide_groups(ids, pos, vel)
    elif kind == "stage":
        ids, pos, vel = load_scene(8)
        a = direct_influence(pos, vel)
        _, f, _ = cumulative_influence(a)
        mam = motif_adjacency(f)
        fn = {
            "direct_influence": lambda: direct_influence(pos, vel),
            "cumulative_influence": lambda: cumulative_influence(a),
            "motif_adjacency": lambda: motif_adjacency(f),
            "cluster": lambda: cluster(mam),
        }[arg]
    elif kind == "dense":
        a = load_dense()
        fn = lambda: cumulative_influence(a)
    else:  # dense, numpy subset DP
        w = normalize(load_dense())
        fn = lambda: [subset_dp(w, s) for s in range(w.shape[0])]
    queue.put(best_time(fn, repeat, budget))


def timed(job, limit, repeat):
    """best_time's result, or None if the job did not finish within `limit` seconds."""
    queue = mp.Queue()
    proc = mp.Process(target=_child, args=(job, repeat, limit, queue))
    proc.start()
    proc.join(limit)
    if proc.is_alive():
        proc.terminate()
        proc.join()
        return None
    if proc.exitcode != 0:
        raise RuntimeError(f"{job} failed in the child process (exit {proc.exitcode})")
    return queue.get()


# ---------------------------------------------------------------- Rust comparison
def run_v2x(binary, command, n):
    out = subprocess.run(
        [binary, command, "--input", str(DATA / f"scene_{n}.json")],
        check=True, capture_output=True, text=True,
    )
    return json.loads(out.stdout)


def compare_with_rust(binary, n):
    ids, pos, vel = load_scene(n)
    a = direct_influence(pos, vel)
    _, f, exact = cumulative_influence(a)
    rust_inf = run_v2x(binary, "influence", n)
    rust_f = np.array(rust_inf["cumulative"])
    rust_a = np.array(rust_inf["direct"])
    scale = max(np.abs(rust_f).max(), 1e-300)
    rust_group = run_v2x(binary, "group", n)
    groups = divide_groups(ids, pos, vel)
    return {
        "n": n,
        "direct_max_abs_diff": float(np.abs(a - rust_a).max()),
        "cumulative_max_rel_diff": float(np.abs(f - rust_f).max() / scale),
        "python_exact": exact,
        "rust_exact": rust_inf["exact"],
        "python_groups": groups,
        "rust_groups": rust_group["groups"],
        "same_groups": sorted(map(sorted, groups)) == sorted(map(sorted, rust_group["groups"])),
    }


def show(result, limit):
    if result is None:
        return f"did not finish in {limit:g} s"
    return f"{result[0] * 1e6:14.1f} us wall, {result[1] * 1e6:14.1f} us CPU"


def fmt(result):
    if result is None:
        return None
    return {"seconds": result[0], "cpu_seconds": result[1], "calls_per_repeat": result[2]}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--v2x", help="path to the v2x binary, to compare results with Rust")
    parser.add_argument("--limit", type=float, default=60.0, help="wall-clock limit per job (s)")
    parser.add_argument("--repeat", type=int, default=7, help="timeit repeats (best is kept)")
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    args = parser.parse_args()

    results = {
        "python": sys.version.split()[0],
        "versions": {
            "numpy": np.__version__, "networkx": nx.__version__, "scikit-learn": sklearn.__version__,
            "scipy": scipy.__version__, "motifcluster": getattr(motifcluster, "__version__", "0.2.3"),
        },
        "machine": platform.platform(),
        "limit_s": args.limit,
        "pipeline": {}, "stages_8": {}, "dense_16_cumulative": None,
        "dense_16_cumulative_numpy_dp": None, "checks": [],
    }
    for n in SCENES:
        r = timed(("pipeline", n), args.limit, args.repeat)
        results["pipeline"][n] = fmt(r)
        print(f"pipeline {n:>2} vehicles: {show(r, args.limit)}", flush=True)
    for stage in ["direct_influence", "cumulative_influence", "motif_adjacency", "cluster"]:
        r = timed(("stage", stage), args.limit, args.repeat)
        results["stages_8"][stage] = fmt(r)
        print(f"stage {stage:<22} (8): {show(r, args.limit)}", flush=True)
    r = timed(("dense", 16), args.limit, args.repeat)
    results["dense_16_cumulative"] = fmt(r)
    print(f"cumulative dense 16: {show(r, args.limit)}", flush=True)
    r = timed(("dense_dp", 16), args.limit, args.repeat)
    results["dense_16_cumulative_numpy_dp"] = fmt(r)
    print(f"cumulative dense 16, numpy subset DP: {show(r, args.limit)}", flush=True)

    # Extrapolation for what did not finish: simple paths x the per-path CPU time of the
    # exact networkx enumeration on the 8-vehicle scene (only rows summed exactly).
    stage = results["stages_8"]["cumulative_influence"]
    if stage:
        per_path = stage["cpu_seconds"] / count_simple_paths(direct_influence(*load_scene(8)[1:]))
        results["seconds_per_path"] = per_path
        # Only where every source is summed exactly (no cutoff): n <= EXACT_LIMIT + 1.
        inputs = {
            f"pipeline_{n}": direct_influence(*load_scene(n)[1:])
            for n in SCENES
            if results["pipeline"][n] is None and n <= EXACT_LIMIT + 1
        }
        if results["dense_16_cumulative"] is None:
            inputs["dense_16_cumulative"] = load_dense()
        results["extrapolated"] = {}
        for name, a in inputs.items():
            paths = count_simple_paths(a)
            results["extrapolated"][name] = {"simple_paths": paths, "seconds": paths * per_path}
            print(f"extrapolated {name}: {paths:.3e} simple paths x {per_path * 1e6:.2f} us = {paths * per_path:.3g} s", flush=True)
    if args.v2x:
        for n in SCENES[:2]:
            check = compare_with_rust(args.v2x, n)
            results["checks"].append(check)
            print(
                f"check {n} vehicles: cumulative max rel diff {check['cumulative_max_rel_diff']:.2e}, "
                f"same groups: {check['same_groups']} (python {check['python_groups']}, rust {check['rust_groups']})",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
