#!/usr/bin/env bash
# Set up everything rehab-envs needs on a fresh Debian/Ubuntu machine (or a laptop):
#   system GL libraries for offscreen MuJoCo rendering, a virtual environment with the CPU
#   build of torch, the package and its test extras. Idempotent; safe to re-run.
set -euo pipefail
VENV="${1:-.venv}"
PYTHON="${PYTHON:-python3}"

need=()
for pkg in libegl1 libgl1 libosmesa6; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ "${#need[@]}" -gt 0 ]; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    echo "setup: installing ${need[*]} (offscreen rendering)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "setup: WARNING: missing ${need[*]}; rendering needs EGL or OSMesa (install them)" >&2
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
# CPU torch first and pinned, so nothing later resolves torch to a CUDA build.
"$VENV/bin/python" -m pip install -q "torch==2.13.0"
"$VENV/bin/python" -m pip install -q -e ".[test]"
"$VENV/bin/python" - <<'PY'
import torch
assert torch.__version__.startswith("2.13.0"), torch.__version__
assert torch.version.cuda is None, f"a CUDA build of torch was installed ({torch.version.cuda})"
print(f"setup: ok (torch {torch.__version__}, CPU build)")
PY
