"""Train an assistance policy with stable-baselines3: the README's entry point.

    python train.py [--env FiveBarCT-v0 | --config FILE] [--set key=value ...]
                    [--algo ppo|sac|td3|recurrent_ppo|ars] [--timesteps N] [--seed S] [--n-envs K]
                    [--out DIR]
    python train.py --resume DIR [--timesteps N]

A thin shim over :func:`agents.train.main` (options, run directory and resuming are
documented there and in ``python train.py --help``); an installed wheel has the same
command as ``rehab-train``.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:   # the checkout's agents/ and rehab_envs/, wherever it runs from
    sys.path.insert(0, str(ROOT))

from agents.train import main as _main  # noqa: E402
from agents.train import parse_args, resolve_config, train  # noqa: E402,F401


def main(argv=None) -> int:
    return _main(argv, prog="python train.py")


if __name__ == "__main__":
    sys.exit(main())
