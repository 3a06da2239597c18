"""The README's Python snippets run as written (from a folder that has the repository's
experiments), so they cannot drift from the package."""
import importlib.util
import os
import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def snippets():
    text = (REPO / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_has_python_snippets():
    assert len(snippets()) >= 2


def test_readme_python_snippets_run(tmp_path, monkeypatch):
    (tmp_path / "experiments").symlink_to(REPO / "experiments")
    monkeypatch.chdir(tmp_path)
    has_box2d = importlib.util.find_spec("Box2D") is not None
    scope: dict = {}
    ran = 0
    for code in snippets():
        if "lunarlander" in code and not has_box2d:
            if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
                # Said in the README: the LunarLander snippet needs box2d.
                assert 'gymnasium[box2d]' in (REPO / "README.md").read_text()
            continue
        exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the README's own code
        ran += 1
    assert ran >= 1
    assert len(scope["res"].etc("dqn")) == 10
    # Listing 5.1 as a dict gives what its file gives.
    import maces
    untimed = lambda r: {k: v for k, v in r.items() if k not in ("wall_s", "sharing_wall_s")}  # noqa: E731
    from_file = maces.run("experiments/frozenlake-qlearning.toml", quiet=True)
    assert sorted(map(untimed, scope["listing"]), key=str) == sorted(map(untimed, from_file), key=str)
