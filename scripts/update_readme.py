"""Rewrite README.md's generated environment table in place (python scripts/update_readme.py)."""
from pathlib import Path

from rehab_envs.docs import BEGIN, END, env_table

path = Path(__file__).resolve().parents[1] / "README.md"
text = path.read_text()
start, stop = text.index(BEGIN), text.index(END) + len(END)
path.write_text(text[:start] + env_table() + text[stop:])
print(f"updated {path}")
