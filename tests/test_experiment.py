"""`v2x experiment` end to end on a small grid (2 methods x 2 counts x 2 seeds) through the
real graph: the files exist, have their fields, and agree with each other."""

import json
import subprocess

import pytest

FIELDS = {
    "method", "vehicles", "seed", "failure", "collision", "crashed_vehicles", "cleared_vehicles",
    "min_pet", "pets", "mean_speed", "mean_delay", "rounds", "fallbacks", "reasoner_calls", "sim_s", "wall_s",
}


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory, bin_dir, ros_env, domain_id):
    out = tmp_path_factory.mktemp("experiment")
    cmd = [
        str(bin_dir / "v2x"), "experiment", "--methods", "iign,ivd", "--vehicles", "2,4", "--seeds", "0-1",
        "--jobs", "2", "--domain-base", str(domain_id + 1), "--out", str(out),
    ]
    done = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    return out


def test_files_and_fields(small_grid):
    for name in ("episodes.jsonl", "summary.json", "summary.md", "fig4_safety_efficiency.png", "fig5_rounds.png"):
        assert (small_grid / name).stat().st_size > 0, name
    episodes = [json.loads(line) for line in (small_grid / "episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 8
    assert {(e["method"], e["vehicles"], e["seed"]) for e in episodes} == {
        (m, n, s) for m in ("iign", "ivd") for n in (2, 4) for s in (0, 1)
    }
    for e in episodes:
        assert FIELDS <= set(e), FIELDS - set(e)
        assert e["failure"] is None, e["failure"]
        assert e["collision"] == bool(e["crashed_vehicles"])
        if e["pets"]:
            assert e["min_pet"] == pytest.approx(min(p["pet"] for p in e["pets"]))
        else:
            assert e["min_pet"] is None
        assert e["fallbacks"] == sum(r["fallback"] for r in e["rounds"])


def test_summary_agrees_with_episodes(small_grid):
    episodes = [json.loads(line) for line in (small_grid / "episodes.jsonl").read_text().splitlines()]
    summary = json.loads((small_grid / "summary.json").read_text())
    assert len(summary["cells"]) == 4
    for cell in summary["cells"]:
        mine = [e for e in episodes if e["method"] == cell["method"] and e["vehicles"] == cell["vehicles"]]
        assert cell["episodes"] == len(mine) == 2
        done = [e for e in mine if e["failure"] is None]
        assert cell["collision_rate"] == pytest.approx(sum(e["collision"] for e in done) / len(done))
        safe = sum(e["failure"] is None and not e["collision"] for e in mine)
        assert cell["safe_passage_rate"] == pytest.approx(safe / len(mine))
        pets = [p["pet"] for e in done for p in e["pets"]]
        if pets:
            assert cell["pet"]["min"] == pytest.approx(min(pets))
            assert cell["pet"]["pairs"] == len(pets)


def test_iign_is_safe_on_the_small_grid(small_grid):
    episodes = [json.loads(line) for line in (small_grid / "episodes.jsonl").read_text().splitlines()]
    for e in (e for e in episodes if e["method"] == "iign"):
        assert not e["collision"], e
        assert sorted(e["cleared_vehicles"]) == sorted(f"cav{i}" for i in range(e["vehicles"]))
