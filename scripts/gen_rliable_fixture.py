"""Reference values for maces's rliable-style aggregates (src/report/aggregate.rs,
src/stats): rliable's own IQM, performance profile and stratified-bootstrap intervals of a
few score samples (one task, as a maces results folder is). Writes
tests/fixtures/rliable_aggregates.json.

    pip install rliable "pandas<3"   (arch, which rliable uses, fails to import with pandas 3)
    python scripts/gen_rliable_fixture.py > tests/fixtures/rliable_aggregates.json
"""
import json
from importlib.metadata import version

import numpy as np
from rliable import library as rly
from rliable import metrics

rng = np.random.default_rng(2026)
samples = {
    "normal-10": rng.normal(150.0, 40.0, 10),
    "skewed-37": rng.gamma(2.0, 60.0, 37) - 200.0,
    "ties-60": np.repeat(rng.integers(0, 12, 20).astype(float) * 25.0, 3),
}
REPS = 50_000
out = {"header": {"generator": "scripts/gen_rliable_fixture.py", "rliable": version("rliable"), "arch": version("arch"),
                  "numpy": np.__version__, "reps": REPS,
                  "description": __doc__.split("\n\n")[0]},
       "samples": []}
for name, x in samples.items():
    scores = {name: x.reshape(-1, 1)}  # runs × tasks
    iqm = float(metrics.aggregate_iqm(x.reshape(-1, 1)))
    mean = float(metrics.aggregate_mean(x.reshape(-1, 1)))
    point, cis = rly.get_interval_estimates(
        scores, lambda s: np.array([metrics.aggregate_iqm(s), metrics.aggregate_mean(s)]), reps=REPS)
    taus = np.linspace(x.min() - 1.0, x.max() + 1.0, 21)
    profile, profile_cis = rly.create_performance_profile(scores, taus, reps=REPS)
    out["samples"].append({
        "name": name, "scores": x.tolist(), "iqm": iqm, "mean": mean,
        "iqm_ci": cis[name][:, 0].tolist(), "mean_ci": cis[name][:, 1].tolist(),
        "taus": taus.tolist(), "profile": profile[name].tolist(),
        "profile_lower": profile_cis[name][0].tolist(), "profile_upper": profile_cis[name][1].tolist(),
    })
print(json.dumps(out))
