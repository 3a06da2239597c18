"""Experiments from Python: maces.run against the CLI, the Gymnasium bridge against the native env,
the K-S test against the Rust one's known values, reports, and errors as exceptions."""
import json
import os
import pathlib
import re
import shutil
import subprocess

import pytest

import maces

REPO = pathlib.Path(__file__).resolve().parents[2]

SMALL = """
name = "py-small"
seed = 3
trials = 3
env = { id = "CartPole-v0" }
goal = { window = 5, bound = 60.0, max_episodes = 40 }
agent = { hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 16, buffer_size = 2000,
          eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 1000 }
[[variants]]
name = "dqn"
[[variants]]
name = "dqn-focused"
agents = 2
sharing = { method = "focused", kappa = 32 }
"""


def untimed(line):
    return {k: v for k, v in line.items() if k not in ("wall_s", "sharing_wall_s")}


def maces_bin():
    path = os.environ.get("MACES_BIN") or REPO / "target" / "release" / "maces"
    if not pathlib.Path(path).exists():
        if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
            raise AssertionError(f"{path} missing: build the CLI first (cargo build --release)")
        pytest.skip(f"{path} missing: run cargo build --release to compare with the CLI")
    return str(path)


def test_run_returns_the_cli_result_lines(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    res = maces.run(str(cfg), threads=2, quiet=True)
    assert len(res) == 3 + 6 and len(res.variant("dqn-focused")) == 6
    subprocess.run([maces_bin(), "run", str(cfg), "--out", str(tmp_path / "cli")], check=True,
                   capture_output=True)
    cli = []
    for v in ("dqn", "dqn-focused"):
        cli += [json.loads(l) for l in (tmp_path / "cli" / "py-small" / f"{v}.jsonl").read_text().splitlines()]
    key = lambda r: (r["variant"], r["trial"], r["agent"])  # noqa: E731
    assert sorted(map(untimed, res), key=key) == sorted(map(untimed, cli), key=key)
    df = res.to_pandas()
    assert set(df["variant"]) == {"dqn", "dqn-focused"} and len(df) == 9


def test_run_writes_a_results_folder_and_report(tmp_path):
    res = maces.run(SMALL, out=str(tmp_path), quiet=True)
    html = maces.report(str(tmp_path / "py-small"))
    assert len(res) == 9
    # The report's table says what the result lines say: per variant its samples, failures
    # and ETC mean; the HTML names every variant and every picture it shows exists.
    md = (tmp_path / "py-small" / "report.md").read_text()
    page = pathlib.Path(html).read_text()
    for v in ("dqn", "dqn-focused"):
        lines = [r for r in res if r["variant"] == v]
        row = next(l for l in md.splitlines() if l.startswith(f"| {v} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[2] == str(len(lines)), row
        assert cells[3] == str(sum(not r["solved"] for r in lines)), row
        assert cells[4] == f"{sum(r['etc'] for r in lines) / len(lines):.2f}", row
        assert f">{v}<" in page, v
    assert page.count("<svg") >= 2, "the HTML shows its plots inline"
    pictures = re.findall(r"\((plots/[^)]+)\)", md)
    assert pictures, "report.md shows its plots"
    for src in pictures:
        assert (tmp_path / "py-small" / src).is_file(), src
    again = maces.run(SMALL, out=str(tmp_path), resume=True, quiet=True)
    assert sorted(map(untimed, again), key=str) == sorted(map(untimed, res), key=str)


BRIDGE = """
name = "bridge"
seed = 5
trials = 2
goal = {{ window = 5, bound = 80.0, max_episodes = 25 }}
env = {{ id = "{env}" {extra} }}
agent = {{ hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 16, buffer_size = 2000,
          eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 800 }}
"""


def test_gymnasium_bridge_gives_the_native_etc_sample():
    # The native env with Gymnasium's reset seeding starts every episode where Gymnasium's
    # CartPole-v1 does for the same seeds; the dynamics are bit-exact, so the learner sees the
    # same steps and the result lines match.
    native = maces.run(BRIDGE.format(env="CartPole-v1", extra=', seeding = "gymnasium"'), quiet=True)
    bridged = maces.run(BRIDGE.format(env="gymnasium:CartPole-v1", extra=""), quiet=True)
    assert [r["etc"] for r in native] == [r["etc"] for r in bridged]
    assert [r["episode_rewards"] for r in native] == [r["episode_rewards"] for r in bridged]
    # With maces's own reset seeding the initial states differ, so the samples do in general.
    own = maces.run(BRIDGE.format(env="CartPole-v1", extra=""), quiet=True)
    assert [r["episode_rewards"] for r in own] != [r["episode_rewards"] for r in native]


def test_bridge_refuses_unsupported_spaces():
    with pytest.raises(RuntimeError, match="Discrete or Box"):
        maces.run(BRIDGE.format(env="gymnasium:Blackjack-v1", extra=""), quiet=True)


def test_ks_2samp_matches_scipy_values():
    """Every case of the scipy fixture, every alternative and method."""
    fixtures = pathlib.Path(os.environ.get("MACES_FIXTURES", REPO / "tests" / "fixtures"))
    cases = json.loads((fixtures / "ks_scipy.json").read_text())["cases"]
    for c in cases:
        for alt, by_method in c["results"].items():
            for method in ("exact", "asymp", "auto"):
                want = by_method.get(method) if isinstance(by_method, dict) else None
                if want is None:
                    continue
                d, p = maces.ks_2samp(c["x"], c["y"], alt, method)
                assert d == want["statistic"], (c["name"], alt, method)
                # Relative, as the Rust conformance test: tiny p-values are checked too.
                wp = want["pvalue"]
                assert abs(p - wp) <= 1e-10 * max(abs(wp), 1e-300) or (wp == 0.0 and p < 1e-300), (
                    c["name"], alt, method, p, wp)
    with pytest.raises(ValueError):
        maces.ks_2samp([], [1.0])


def test_python_messages_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="no such experiment file"):
        maces.run(str(tmp_path / "nonexistent.toml"))
    with pytest.raises(ValueError, match="no variant named"):
        maces.run(SMALL, variants=["nope"])
    # One name as a string is that variant, not its letters.
    res = maces.run(SMALL.replace("trials = 3", "trials = 1"), variants="dqn", quiet=True)
    assert {r["variant"] for r in res} == {"dqn"}


def test_errors_are_python_exceptions(tmp_path):
    with pytest.raises(ValueError, match="agent.lr"):
        maces.run(SMALL.replace("lr = 1e-3", "lr = -1.0"))
    with pytest.raises(ValueError, match="gymnasium:<id>"):
        maces.run(SMALL.replace('"CartPole-v0"', '"Nope-v9"'))
    with pytest.raises(ValueError):
        maces.report(str(tmp_path / "missing"))


SMALL_DICT = {
    "name": "py-small",
    "seed": 3,
    "trials": 3,
    "env": {"id": "CartPole-v0"},
    "goal": {"window": 5, "bound": 60.0, "max_episodes": 40},
    "agent": {"hidden": [16, 8], "lr": 1e-3, "gamma": 0.99, "batch_size": 16, "buffer_size": 2000,
              "eps_start": 1.0, "eps_final": 0.05, "eps_decay_frames": 1000},
    "variants": [{"name": "dqn"},
                 {"name": "dqn-focused", "agents": 2, "sharing": {"method": "focused", "kappa": 32}}],
}


def test_a_dict_config_runs_as_its_toml_file_does():
    """Listing 5.1's dict form: the same keys as the TOML file give the same results."""
    import numpy as np
    d = json.loads(json.dumps(SMALL_DICT))
    d["agent"]["lr"] = np.float64(1e-3)  # numpy scalars pass as numbers
    from_dict = maces.run(d, threads=2, quiet=True)
    from_toml = maces.run(SMALL, threads=2, quiet=True)
    key = lambda r: (r["variant"], r["trial"], r["agent"])  # noqa: E731
    assert len(from_dict) == 9
    assert sorted(map(untimed, from_dict), key=key) == sorted(map(untimed, from_toml), key=key)


def test_a_heterogeneous_team_runs_from_a_dict():
    """`agents` as a list of dicts: each member's own keys, its name on its result lines."""
    d = json.loads(json.dumps(SMALL_DICT))
    d["variants"] = [{"name": "team", "sharing": {"method": "naive", "kappa": 32},
                      "agents": [{"name": "big", "agent": {"hidden": [32, 32]}},
                                 {"name": "noisy", "obs_noise": {"index": 1, "std": 0.3}}]}]
    results = maces.run(d, threads=2, quiet=True)
    assert sorted((r["member"], r["agent"]) for r in results) == \
        sorted([("big", 0), ("noisy", 1)] * 3)
    assert all(r["experiences_received"] > 0 for r in results)
    d["variants"][0]["agents"][1]["agent"] = {"lr": -1.0}
    with pytest.raises(ValueError, match=r"agents\[1\] \(`noisy`\)\.agent\.lr"):
        maces.run(d, quiet=True)


def test_a_bad_dict_config_names_the_key_path():
    d = json.loads(json.dumps(SMALL_DICT))
    d["agent"]["lr"] = -1.0
    with pytest.raises(ValueError, match=r"agent\.lr"):
        maces.run(d, quiet=True)
    d = json.loads(json.dumps(SMALL_DICT))
    d["goal"]["bound"] = float("nan")
    with pytest.raises(ValueError, match="config dict"):
        maces.run(d, quiet=True)
    d = json.loads(json.dumps(SMALL_DICT))
    d["agent"]["lr"] = object()
    with pytest.raises(ValueError, match="not a number"):
        maces.run(d, quiet=True)
