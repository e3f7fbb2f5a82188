"""`v2x experiment --reasoner embedded` (SmolLM2 behind the run's own `v2x llm-serve`, every
negotiating node an HTTP client of it) and `--reasoner replay` of that run, end to end
through the real graph: the exchanges are published, transcribed and counted, safety does
not depend on the model, and the replay reproduces the run exactly with no model."""

import json
import subprocess
from collections import Counter

import pytest

GRID = ["--methods", "iign", "--vehicles", "2,3", "--seeds", "0", "--jobs", "1"]
DECISIONS = {"viewpoint", "classify", "resolve", "global_order"}


def run_experiment(bin_dir, ros_env, domain, out, *extra):
    cmd = [str(bin_dir / "v2x"), "experiment", *GRID, "--domain-base", str(domain), "--out", str(out), *extra]
    done = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-4000:]
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


def exchanges(out, episode):
    path = out / "episodes" / f"{episode['method']}_n{episode['vehicles']}_s{episode['seed']}" / "exchanges.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def embedded(tmp_path_factory, bin_dir, ros_env, domain_id):
    out = tmp_path_factory.mktemp("embedded")
    return out, run_experiment(bin_dir, ros_env, domain_id + 1, out, "--reasoner", "embedded")


@pytest.fixture(scope="module")
def replayed(embedded, tmp_path_factory, bin_dir, ros_env, domain_id):
    out = tmp_path_factory.mktemp("replay")
    return out, run_experiment(bin_dir, ros_env, domain_id + 2, out, "--reasoner", "replay", "--replay-from", str(embedded[0]))


def test_the_model_is_asked_and_every_exchange_is_kept(embedded):
    out, episodes = embedded
    assert len(episodes) == 2
    kinds = Counter()
    for e in episodes:
        assert e["failure"] is None, e["failure"]
        ex = exchanges(out, e)
        llm = e["llm"]
        assert llm["calls"] == len(ex) > 0
        assert llm["valid"] + llm["invalid"] + llm["failed"] == len(ex)
        assert llm["valid"] == sum(x["validation"]["status"] == "valid" for x in ex)
        assert llm["prompt_tokens"] == sum(x["prompt_tokens"] for x in ex)
        assert llm["completion_tokens"] == sum(x["completion_tokens"] for x in ex)
        assert llm["latency_max_s"] == pytest.approx(max(x["latency_s"] for x in ex))
        for x in ex:
            kinds[x["decision"]] += 1
            assert x["model"] == "smollm2-135m-instruct"
            assert x["prompt"] and x["system"] and x["latency_s"] > 0
            if x["validation"]["status"] == "valid":
                json.loads(x["reply"])  # a usable reply is JSON
    assert set(kinds) <= DECISIONS
    # Viewpoints, the group's classification and the RSU's global order all went to the model.
    assert {"viewpoint", "classify", "global_order"} <= set(kinds), kinds


def test_safety_does_not_depend_on_the_model(embedded):
    _, episodes = embedded
    for e in episodes:
        assert not e["collision"], e
        assert sorted(e["cleared_vehicles"]) == sorted(f"cav{i}" for i in range(e["vehicles"]))


def test_the_summary_reports_calls_tokens_and_latency(embedded):
    out, episodes = embedded
    summary = json.loads((out / "summary.json").read_text())
    for cell in summary["cells"]:
        mine = [e for e in episodes if e["vehicles"] == cell["vehicles"]]
        assert cell["llm"]["calls"] == sum(e["llm"]["calls"] for e in mine)
        assert cell["llm"]["prompt_tokens"]["mean"] == pytest.approx(
            sum(e["llm"]["prompt_tokens"] for e in mine) / len(mine))
    assert "## LLM reasoner" in (out / "summary.md").read_text()


def test_replay_reproduces_the_run_exactly(embedded, replayed):
    (out_a, a), (out_b, b) = embedded, replayed
    same = ("collision", "crashed_vehicles", "cleared_vehicles", "min_pet", "pets", "mean_speed", "mean_delay",
            "rounds", "fallbacks", "reasoner_calls", "sim_s")
    for x, y in zip(a, b, strict=True):
        assert y["failure"] is None, y["failure"]
        for key in same:
            assert x[key] == y[key], key
        ex_a, ex_b = exchanges(out_a, x), exchanges(out_b, y)
        assert len(ex_a) == len(ex_b)
        # The same prompts got the same replies (in the order each node asked them).
        key = lambda ex: sorted((e["subject"], e["decision"], e["round"], e["prompt"], e["reply"]) for e in ex)
        assert key(ex_a) == key(ex_b)
        assert all(e["latency_s"] < 0.5 for e in ex_b), "replay asks no model"
