"""Generate the motif adjacency matrix fixtures checked by `tests/motif_reference.rs`.

The reference is PyPI `motifcluster` 0.2.3 (Underwood, Elliott, Cucuringu 2020):
every case is the dense output of

    motifcluster.motifadjacency.build_motif_adjacency_matrix(adj, motif, type, weight, "dense")

for every motif (Ms, Md, M1..M13), type (func, struc) and weighting (unweighted, mean,
product) on a fixed set of seeded digraphs (sizes 2..9, dense and sparse, zero rows,
self-loops, integer weights, the all-zero graph).

Run it from any directory, in a throwaway virtual environment outside the repository:

    python3.12 -m venv /tmp/venv-motif
    /tmp/venv-motif/bin/pip install motifcluster==0.2.3
    /tmp/venv-motif/bin/python nodes/core/tests/data/gen_motif_fixtures.py

It overwrites `motif_fixtures.json` next to this script. The output is deterministic
(seeded NumPy generator); commit both files together.
"""

import json
from importlib.metadata import version
from pathlib import Path

import numpy as np
from motifcluster.motifadjacency import build_motif_adjacency_matrix

MOTIFCLUSTER_VERSION = "0.2.3"
MOTIFS = ["Ms", "Md"] + [f"M{i}" for i in range(1, 14)]
TYPES = ["func", "struc"]
WEIGHTS = ["unweighted", "mean", "product"]
SEED = 20240607
OUT = Path(__file__).with_name("motif_fixtures.json")


def weighted(rng, n, density, self_loops=False, scale=1.0):
    """Uniform weights in (0, scale], each entry kept with probability `density`."""
    w = np.round(rng.uniform(0.05, 1.0, (n, n)) * scale, 6)
    mask = rng.random((n, n)) < density
    adj = np.where(mask, w, 0.0)
    if not self_loops:
        np.fill_diagonal(adj, 0.0)
    return adj


def graphs(rng):
    """The input digraphs, as (name, adjacency matrix) pairs."""
    out = [
        ("n2_mutual", np.array([[0.0, 0.7], [0.3, 0.0]])),
        ("n3_dense", weighted(rng, 3, 0.9)),
        ("n4_sparse", weighted(rng, 4, 0.4)),
        ("n4_all_zero", np.zeros((4, 4))),
    ]

    g = weighted(rng, 5, 0.6, self_loops=True)
    np.fill_diagonal(g, np.round(rng.uniform(0.1, 2.0, 5), 6))
    out.append(("n5_self_loops", g))

    g = weighted(rng, 6, 0.7)
    g[[1, 4], :] = 0.0
    g[:, 2] = 0.0
    out.append(("n6_zero_rows_and_column", g))

    # Mostly reciprocal support with asymmetric weights: many double edges.
    g = weighted(rng, 7, 0.55)
    support = (g + g.T) > 0
    g = np.where(support, np.round(rng.uniform(0.05, 1.0, (7, 7)), 6), 0.0)
    g[0, 3] = 0.0
    g[5, 1] = 0.0
    np.fill_diagonal(g, 0.0)
    out.append(("n7_mostly_mutual", g))

    # Weights spread over six orders of magnitude.
    g = weighted(rng, 8, 0.6)
    g = np.round(g * 10.0 ** rng.integers(-3, 4, (8, 8)), 9)
    out.append(("n8_mixed_scale", g))

    out.append(("n9_dense_self_loops", weighted(rng, 9, 0.85, self_loops=True, scale=3.0)))
    out.append(("n9_sparse", weighted(rng, 9, 0.25)))

    g = (rng.random((6, 6)) < 0.5).astype(np.int64)
    np.fill_diagonal(g, 0)
    out.append(("n6_binary_unweighted", g))

    g = rng.poisson(2.0, (5, 5)) * (rng.random((5, 5)) < 0.7)
    np.fill_diagonal(g, 0)
    out.append(("n5_poisson_integer", g.astype(np.int64)))
    return out


def main():
    installed = version("motifcluster")
    if installed != MOTIFCLUSTER_VERSION:
        raise SystemExit(f"need motifcluster {MOTIFCLUSTER_VERSION}, found {installed}")
    rng = np.random.default_rng(SEED)
    lines = []
    graph_list = graphs(rng)
    for gi, (_, adj) in enumerate(graph_list):
        for motif in MOTIFS:
            for mtype in TYPES:
                for weight in WEIGHTS:
                    case = {"graph": gi, "motif": motif, "type": mtype, "weight": weight}
                    try:
                        mam = build_motif_adjacency_matrix(adj, motif, mtype, weight, "dense")
                        case["mam"] = np.asarray(mam.toarray(), dtype=float).tolist()
                    except Exception as err:  # recorded: the Rust side must reject it too
                        case["error"] = f"{type(err).__name__}: {err}"
                    lines.append(json.dumps(case, separators=(",", ":")))
    header = {
        "generator": "nodes/core/tests/data/gen_motif_fixtures.py",
        "motifcluster": installed,
        "numpy": version("numpy"),
        "scipy": version("scipy"),
        "seed": SEED,
        "call": 'build_motif_adjacency_matrix(adj, motif, type, weight, "dense")',
        "graphs": [{"name": name, "adj": np.asarray(adj, dtype=float).tolist()} for name, adj in graph_list],
    }
    head = json.dumps(header, separators=(",", ":"))
    OUT.write_text(head[:-1] + ',"cases":[\n' + ",\n".join(lines) + "\n]}\n")
    print(f"wrote {len(lines)} cases on {len(graph_list)} graphs to {OUT}")


if __name__ == "__main__":
    main()
