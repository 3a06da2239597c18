"""The issue-17 table from results folders of experiments/focused-scaling.toml.

    python scripts/focused_scaling_table.py results/focused-scaling [results-2027/focused-scaling ...]

Per folder (one experiment seed) and environment: ETC mean ± std, failures, and the two-sample
K-S p-value of every sharing variant against 1-agent DQN and against 2-agent Naive ES
(maces.ks_2samp: scipy's exact algorithm, checked against scipy in maces's tests). Needs the
maces Python package (scripts/python-tests.sh builds it into target/py-venv).
"""
import json
import sys
from pathlib import Path
from statistics import mean, pstdev

import maces


def etcs(folder: Path, variant: str):
    path = folder / f"{variant}.jsonl"
    return [json.loads(line)["etc"] for line in path.read_text().splitlines() if line.strip()], [
        json.loads(line)["solved"] for line in path.read_text().splitlines() if line.strip()
    ]


def main() -> None:
    for arg in sys.argv[1:]:
        folder = Path(arg)
        seed = json.loads((folder / "manifest.json").read_text())["experiment"]["seed"]
        names = sorted({p.stem for p in folder.glob("*.jsonl")})
        # Variants are named <env>-<method> (or just <method> in a one-environment folder).
        envs = sorted({n[: -len("dqn")] for n in names if n.endswith("dqn")})
        print(f"## seed {seed} ({folder})\n")
        print("| env | variant | n | fail | ETC mean ± std | vs DQN: change, K-S p | vs Naive: change, K-S p |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for env in envs:
            dqn, _ = etcs(folder, f"{env}dqn")
            naive, _ = etcs(folder, f"{env}naive")
            for n in [x for x in names if x.startswith(env)]:
                e, solved = etcs(folder, n)
                method = n[len(env):]
                cells = [env.rstrip("-") or "-", method, str(len(e)), str(solved.count(False)),
                         f"{mean(e):.1f} ± {pstdev(e):.1f}"]
                for base, bname in ((dqn, "dqn"), (naive, "naive")):
                    if method == bname or (bname == "naive" and method == "dqn"):
                        cells.append("")
                        continue
                    _, p = maces.ks_2samp(e, base)
                    cells.append(f"{100 * (mean(base) - mean(e)) / mean(base):+.1f} %, {p:.2g}")
                print("| " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
