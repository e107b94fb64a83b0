"""The README's environment table is generated from the code (python -m rehab_envs.docs)."""
from pathlib import Path

from rehab_envs.docs import BEGIN, END, env_table

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_env_table_matches_the_code():
    text = README.read_text()
    start, stop = text.index(BEGIN), text.index(END) + len(END)
    assert text[start:stop] == env_table(), "regenerate with: python -m rehab_envs.docs"


def test_readme_gives_the_two_commands_and_ci_runs_the_test_one():
    text = README.read_text()
    assert "make run" in text and "make test" in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert "make test" in ci
