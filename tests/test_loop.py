"""The clutter protocols in the loop: rounds, the reference policies, runs that resume and
give the same bytes, the paired comparison, and the command line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.loop.policy import Grasps
from grasp_bench.loop.protocol import LoopConfig, RoundState, load_loop_config, run_round
from grasp_bench.loop.registry import load_policy

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
ENDS = {"clear", "failures", "no grasp", "no points", "targets gone", "attempts"}


def _cfg(**changes) -> LoopConfig:
    return dataclasses.replace(load_loop_config("default"),
                               **{"objects": 3, "rounds": 2, "seeds": (0,), **changes})


def _cli(*args: str):
    return CliRunner().invoke(main, list(args))


class Scripted:
    """A policy that answers from a list (None: no grasp) and records what it saw."""

    name = "scripted"

    def __init__(self, answers):
        self.answers, self.seen = list(answers), []

    def __call__(self, obs):
        self.seen.append(obs)
        answer = self.answers.pop(0) if self.answers else None
        return Grasps.none() if answer is None else Grasps.of([answer])


def _check_rules(rec: dict, cfg: LoopConfig) -> None:
    """What every round record must satisfy, whoever played it."""
    assert rec["end"] in ENDS
    assert len(rec["attempts"]) <= cfg.max_attempts
    assert rec["successes"] == sum(a["success"] for a in rec["attempts"])
    assert 0 <= rec["successes"] <= rec["targets"] <= len(rec["objects"])
    run = 0
    for k, a in enumerate(rec["attempts"]):
        run = 0 if a["success"] else run + 1
        # max_failures in a row end the round at once
        assert run < cfg.max_failures or k == len(rec["attempts"]) - 1
    if rec["end"] == "failures":
        assert run == cfg.max_failures
    lifted = [a["lifted"] for a in rec["attempts"] if a["lifted"]]
    gone = set(lifted) | {n for a in rec["attempts"] for n in a["fell"]}
    assert set(rec["left"]) == set(rec["objects"]) - gone
    if rec["end"] == "clear":
        assert rec["left"] == []


def test_grasps_are_checked():
    with pytest.raises(ConfigError, match="one of each"):
        Grasps(np.zeros((2, 3)), np.zeros((1, 4)), np.zeros(2))
    with pytest.raises(ConfigError, match="NaN"):
        Grasps([[0, 0, np.nan]], [[1, 0, 0, 0]], [0.05])
    with pytest.raises(ConfigError, match="zero quaternion"):
        Grasps([[0, 0, 0]], [[0, 0, 0, 0]], [0.05])
    g = Grasps([[0, 0, 0]], [[2, 0, 0, 0]], [0.05])
    assert np.allclose(g.quaternions, [[1, 0, 0, 0]]) and len(g) == 1
    assert len(Grasps.none()) == 0


def test_policies_are_found_by_name_entry_point_or_module(tmp_path, monkeypatch):
    assert load_policy("heuristic").name == "heuristic"
    assert load_policy("oracle", {"candidates": "3"}).candidates == 3
    with pytest.raises(ConfigError, match="unknown policy 'nope'"):
        load_policy("nope")
    with pytest.raises(ConfigError, match="no option 'speed'"):
        load_policy("oracle", {"speed": "1"})
    with pytest.raises(ConfigError, match="takes no options"):
        load_policy("random", {"k": "1"})
    with pytest.raises(ConfigError, match="cannot import"):
        load_policy("no_such_module_here:make")
    (tmp_path / "mine.py").write_text(
        "class P:\n    name = 'mine'\n    def __call__(self, obs):\n        return None\n"
        "def make(**kw):\n    return P()\ndef bad():\n    return 3\n")
    monkeypatch.chdir(tmp_path)
    assert load_policy("mine:make").name == "mine"
    with pytest.raises(ConfigError, match="not a callable policy"):
        load_policy("mine:bad")
    with pytest.raises(ConfigError, match="does not take these options"):
        load_policy("mine:bad", {"x": "1"})


def test_a_config_refuses_what_it_cannot_play():
    with pytest.raises(ValueError, match="task"):
        _cfg(task="sort")
    with pytest.raises(ValueError, match="objects"):
        _cfg(objects=9)
    with pytest.raises(ValueError, match="seeds"):
        _cfg(seeds=(1, 1))
    with pytest.raises(ValueError, match="rounds"):
        _cfg(rounds=0)
    # the protocol's identity ignores how many rounds and seeds are played, not what a round is
    assert _cfg().protocol_hash("c") == _cfg(rounds=7, seeds=(3, 4)).protocol_hash("c")
    assert _cfg().protocol_hash("c") != _cfg(max_failures=3).protocol_hash("c")
    assert _cfg().protocol_hash("c") != _cfg().protocol_hash("another catalogue")
    assert _cfg().config_hash() != _cfg(rounds=7).config_hash()


def test_a_round_of_the_rule_keeps_the_rules_and_is_the_same_twice(catalogue):
    cfg = _cfg()
    rec = run_round(catalogue, load_policy("heuristic"), cfg, 0, 0)
    _check_rules(rec, cfg)
    assert rec["attempts"], "the rule always answers"
    assert rec == run_round(catalogue, load_policy("heuristic"), cfg, 0, 0)
    # another round is another scene; the same round of another task the same scene
    other = run_round(catalogue, load_policy("heuristic"), cfg, 0, 1)
    assert other["objects"] != rec["objects"]
    target = run_round(catalogue, load_policy("heuristic"), _cfg(task="target"), 0, 0)
    assert target["objects"] == rec["objects"]


def test_a_policy_sees_each_new_layout_and_ends_the_round_with_no_grasp(catalogue):
    cfg = _cfg(kind="packed")
    rule = load_policy("heuristic")
    first = run_round(catalogue, rule, cfg, 0, 0)
    # Replay the rule's first grasp, then give none: the round stops there.
    seen = Scripted([])
    assert run_round(catalogue, seen, cfg, 0, 0)["end"] == "no grasp"
    obs = seen.seen[0]
    g = rule(obs)
    script = Scripted([(g.positions[0], g.quaternions[0], float(g.widths[0])), None])
    rec = run_round(catalogue, script, cfg, 0, 0)
    assert rec["end"] == "no grasp" and len(rec["attempts"]) == 1
    assert rec["attempts"][0] == first["attempts"][0]
    assert [o.attempt for o in script.seen] == [0, 1]
    assert script.seen[1].seed != script.seen[0].seed
    if rec["attempts"][0]["success"]:  # what was lifted is gone from the next capture
        assert len(rec["left"]) == len(rec["objects"]) - 1
        assert not np.array_equal(script.seen[0].points, script.seen[1].points)


def test_a_failing_policy_is_one_line(catalogue):
    class Broken:
        name = "broken"

        def __call__(self, obs):
            raise RuntimeError("out of memory on the GPU")

    class Wrong:
        name = "wrong"

        def __call__(self, obs):
            return {"grasps": []}

    with pytest.raises(GraspBenchError, match="'broken' failed on attempt 0: RuntimeError"):
        run_round(catalogue, Broken(), _cfg(), 0, 0)
    with pytest.raises(GraspBenchError, match="returned dict"):
        run_round(catalogue, Wrong(), _cfg(), 0, 0)


def test_the_target_task_counts_only_the_named_class(catalogue):
    cfg = _cfg(task="target", objects=4)
    for index in range(2):
        rec = run_round(catalogue, load_policy("heuristic"), cfg, 0, index)
        _check_rules(rec, cfg)
        classes = {catalogue.entry(n).class_id for n in rec["objects"]}
        assert rec["target_class"] in classes
        assert rec["targets"] == sum(catalogue.entry(n).class_id == rec["target_class"]
                                     for n in rec["objects"])
        for a in rec["attempts"]:
            assert a["success"] == (a["lifted"] is not None
                                    and a["class"] == rec["target_class"])
        if rec["end"] == "targets gone":  # each lifted, or knocked off the workspace
            fell = sum(catalogue.entry(n).class_id == rec["target_class"]
                       for a in rec["attempts"] for n in a["fell"])
            assert rec["successes"] + fell == rec["targets"]


def test_the_oracle_clears_more_than_the_rule(catalogue):
    """The ceiling: executed in the same physics it verified in, it is never under the rule
    over a few rounds, and what it executes first held."""
    cfg = _cfg(kind="packed", rounds=3)
    oracle, rule = load_policy("oracle", {"n_grasps": "24", "iterations": "30"}), \
        load_policy("heuristic")
    got = {"oracle": 0, "rule": 0}
    for index in range(2):
        o = run_round(catalogue, oracle, cfg, 0, index)
        r = run_round(catalogue, rule, cfg, 0, index)
        _check_rules(o, cfg)
        got["oracle"] += o["successes"]
        got["rule"] += r["successes"]
        # It executes only what it verified: every attempt held, and it stops, not fails.
        assert o["attempts"] and all(a["success"] for a in o["attempts"])
        assert o["end"] in ("clear", "no grasp")
    assert got["oracle"] >= got["rule"]


def test_the_oracle_escalates_then_stops_where_nothing_holds(catalogue, monkeypatch):
    """Where none of its candidates holds it labels again with ``escalate`` times the grasps
    and tries that many times the candidates; where none of those holds it returns none."""
    import grasp_bench.simulation.scene_trial as st

    real, tried = st.scene_trial, []

    def dropped(*args, **kwargs):
        tried.append(1)
        return dataclasses.replace(real(*args, **kwargs), success=False)

    monkeypatch.setattr(st, "scene_trial", dropped)
    oracle = load_policy("oracle", {"n_grasps": "12", "iterations": "10", "candidates": "2",
                                    "escalate": "3"})
    rec = run_round(catalogue, oracle, _cfg(rounds=1), 0, 0)
    assert rec["attempts"] == [] and rec["end"] == "no grasp"
    assert len(tried) == 2 + 2 * 3
    # On the target task it then tries to lift another object out of the way (2 more).
    tried.clear()
    rec = run_round(catalogue, oracle, _cfg(rounds=1, task="target"), 0, 0)
    assert rec["attempts"] == [] and rec["end"] == "no grasp" and len(tried) == 2 + 2 * 3 + 2
    with pytest.raises(ConfigError, match="escalate"):
        load_policy("oracle", {"escalate": "0"})


def test_a_round_sheet_is_drawn(catalogue, tmp_path):
    from PIL import Image

    from grasp_bench.pictures.loop_sheet import round_sheet

    record = RoundState()
    rec = run_round(catalogue, load_policy("heuristic"), _cfg(), 0, 0, record=record)
    assert len(record.captures) == len(rec["attempts"]) + 1
    png = round_sheet(record, rec, tmp_path / "round.png")
    with Image.open(png) as img:
        assert img.size[1] > 300 * len(record.captures)


@pytest.mark.heavy
def test_a_run_is_the_same_bytes_on_any_workers_on_dask_and_after_an_interruption(tmp_path):
    from grasp_bench.loop.runner import run_loop, work_folder

    cfg = _cfg(rounds=2, seeds=(0, 1), objects=2)
    a = run_loop("random", {}, cfg, tmp_path / "a.json")
    run_loop("random", {}, cfg, tmp_path / "b.json", workers=2)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert a["clouds"] == 4 and [r["seed"] for r in a["rounds"]] == [0, 0, 1, 1]
    # A lost round and a damaged one are played again; the result is the same.
    jobs = sorted((work_folder(tmp_path / "a.json") / "jobs").glob("*.npz"))
    assert len(jobs) == 4
    jobs[0].unlink()
    jobs[1].write_bytes(b"not a job")
    (tmp_path / "a.json").unlink()
    run_loop("random", {}, cfg, tmp_path / "a.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        run_loop("random", {}, cfg, tmp_path / "dask.json", client=client)
    assert (tmp_path / "dask.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    with pytest.raises(GraspBenchError, match="holds another run"):
        run_loop("heuristic", {}, cfg, tmp_path / "a.json")
    with pytest.raises(GraspBenchError, match="holds another run"):
        run_loop("random", {}, dataclasses.replace(cfg, objects=3), tmp_path / "a.json")


def test_summary_and_paired_comparison():
    from grasp_bench.scoring.loop_scoring import compare_loops, summarise

    cfg = _cfg(seeds=(0, 1))

    def rec(seed, index, outcomes, objects=3):
        return {"seed": seed, "round": index, "successes": sum(outcomes), "targets": objects,
                "attempts": [{"success": o, "fell": []} for o in outcomes], "end": "clear"}

    a = [rec(0, 0, [1, 1, 1]), rec(1, 0, [1, 0, 1, 1])]
    b = [rec(0, 0, [0, 0]), rec(1, 0, [1, 0, 0])]
    sa, sb = summarise(a, cfg, "h"), summarise(b, cfg, "h")
    assert sa["grasp_success"]["rate"] == round(6 / 7, 4)
    assert sa["declutter_rate"]["rate"] == 1.0 and sb["declutter_rate"]["rate"] == round(1 / 6, 4)
    assert sa["grasp_success"]["per_seed"] == [1.0, 0.75]
    lo, hi = sb["grasp_success"]["ci95"]
    assert lo <= sb["grasp_success"]["rate"] <= hi
    ra = {"model": "a", "task": "declutter", "kind": "pile", "protocol_hash": "h", "rounds": a,
          **sa}
    rb = {"model": "b", "task": "declutter", "kind": "pile", "protocol_hash": "h", "rounds": b,
          **sb}
    c = compare_loops(ra, rb)
    assert c["metrics"]["declutter_rate"]["diff"] == round(1.0 - 1 / 6, 4)
    assert c["rounds_better"] == {"a": 2, "b": 0, "tied": 0}
    assert c["mcnemar_first_attempt"]["only_a"] == 1
    with pytest.raises(GraspBenchError, match="different protocol_hash"):
        compare_loops(ra, {**rb, "protocol_hash": "other"})
    with pytest.raises(GraspBenchError, match="different rounds"):
        compare_loops(ra, {**rb, "rounds": b[:1]})


def test_the_command_plays_compares_and_enters(tmp_path, monkeypatch):
    from grasp_bench.scoring.leaderboard import (
        _loop_provenance,
        load_entries,
        make_entry,
        render,
        write_entry,
    )

    monkeypatch.chdir(tmp_path)
    common = ["--rounds", "2", "--seeds", "0", "--objects", "2", "--scenes", "packed"]
    r = _cli("declutter", "heuristic", *common, "--out", "rule.json", "--sheet", "round.png")
    assert r.exit_code == 0, r.output
    assert "grasp success" in r.output and Path("round.png").stat().st_size > 0
    r = _cli("declutter", "random", *common, "--out", "random.json", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["model"] == "random"
    r = _cli("compare", "rule.json", "random.json", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["rounds"] == 2
    # bad input: one line, exit 2, nothing written
    for args, says in ((["--seeds", "0,x"], "--seeds"), (["--option", "k"], "KEY=VALUE"),
                       (["--option", "candidates=x"], "whole numbers")):
        r = _cli("declutter", "oracle" if "candidates=x" in args else "heuristic", *args,
                 "--out", "bad.json")
        assert r.exit_code == 2 and says in r.output and len(r.output.strip().splitlines()) == 1
        assert not Path("bad.json").exists()
    Path("score.json").write_text(json.dumps({"model": "x", "per_cloud": []}))
    r = _cli("compare", "rule.json", "score.json")
    assert r.exit_code == 2 and "loop result" in r.output
    tampered = json.loads(Path("rule.json").read_text())
    tampered["rounds"][0]["successes"] += 5
    Path("tampered.json").write_text(json.dumps(tampered))
    r = _cli("compare", "tampered.json", "rule.json")
    assert r.exit_code == 2 and "round 0 is malformed" in r.output
    Path("a-file").write_text("")
    r = _cli("declutter", "heuristic", *common, "--out", "a-file/x.json")
    assert r.exit_code == 2 and "cannot make the run's work folder" in r.output
    # an entry of a loop run, on a loop table that says how to play it again
    entry = make_entry([json.loads(Path("rule.json").read_text())], seeds=[0], parameters=0,
                       command="grasp-bench declutter heuristic --scenes packed")
    assert entry["split"] == "declutter-packed" and entry["reference"]
    assert entry["metrics"]["grasp_success"]["mean"] == json.loads(
        Path("rule.json").read_text())["grasp_success"]["rate"]
    write_entry(entry, tmp_path / "entries")
    render(tmp_path / "entries", tmp_path)
    table = (tmp_path / "LEADERBOARD.md").read_text()
    assert "## grasp_bench-loop@0.1.0, split declutter-packed" in table
    # 2 objects a round is not the shipped protocol's 5: the table says so
    assert entry["shipped_protocol"] is False and "Protocol: not the shipped one" in table
    assert f"| 1; {entry['clouds']} rounds |" in table  # a loop row says how many it played
    shipped = {**entry, "shipped_protocol": True}
    assert _loop_provenance("declutter-packed", [(Path("e.json"), shipped)]).startswith(
        "the shipped one, `grasp-bench declutter POLICY --task declutter --scenes packed`")
    from grasp_bench.loop.runner import shipped_protocol_hash

    default = dataclasses.replace(load_loop_config("default"), kind="packed")
    assert shipped_protocol_hash("declutter", "packed") != json.loads(
        Path("rule.json").read_text())["protocol_hash"]
    assert default.rounds == 100  # the shipped protocol counts 5 objects a round, not 2
    assert "| model | grasp success | declutter rate | seeds | kind |" in table
    assert load_entries(tmp_path / "entries")


def test_the_example_policy_runs_in_the_loop(monkeypatch, tmp_path):
    monkeypatch.chdir(EXAMPLES)
    out = tmp_path / "example.json"
    r = _cli("declutter", "loop_policy:make", "--option", "radius=0.05", "--rounds", "1",
             "--seeds", "0", "--objects", "2", "--out", str(out))
    assert r.exit_code == 0, r.output
    result = json.loads(out.read_text())
    assert result["model"] == "highest-point" and result["options"] == {"radius": "0.05"}
    assert result["rounds"][0]["attempts"]


TORCH_POLICY = '''
import torch

from grasp_bench.api import Grasps


class TorchPolicy:
    name = "torchy"

    def __init__(self):
        torch.set_num_threads(2)
        self.w = torch.ones(2_000_000) * 2.0  # torch's OpenMP threads, where it is made

    def __call__(self, obs):
        float((self.w * 2.0).sum())
        return Grasps.none()


def make(**options):
    return TorchPolicy()
'''


@pytest.mark.heavy
def test_a_policy_that_ran_torch_in_the_parent_plays_on_two_workers(tmp_path):
    """The command makes the policy once before the pool starts (to check its name and
    options): a network's loading runs torch's OpenMP threads there, and a forked worker
    then hung at its first parallel loop; spawned workers do not."""
    import subprocess
    import sys

    (tmp_path / "torchy.py").write_text(TORCH_POLICY)
    cli = Path(sys.executable).parent / "grasp-bench"
    proc = subprocess.run([str(cli), "declutter", "torchy:make", "--rounds", "2", "--seeds",
                           "0", "--objects", "2", "--workers", "2", "--out", "r.json"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rounds = json.loads((tmp_path / "r.json").read_text())["rounds"]
    assert [r["end"] for r in rounds] == ["no grasp", "no grasp"]
