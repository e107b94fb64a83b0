"""Reproductions of the source papers' own experiments (``evaluate.py --reproduce NAME``).

Each module ``rehab_envs.reproduce.<name>`` exposes ``run(out_dir: pathlib.Path) -> list[Row]``;
it writes its figures into ``out_dir`` and returns the rows that
:func:`rehab_envs.reproduce.common.write_reproduction` turns into ``reproduction.csv``.
"""
PAPERS = {
    "peng": "rehab_envs.reproduce.peng",
    "zhang": "rehab_envs.reproduce.zhang",
    "chen": "rehab_envs.reproduce.chen",
    "mancisidor": "rehab_envs.reproduce.mancisidor",
}
