#!/usr/bin/env bash
# Re-resolve requirements/direct.txt in a scratch venv and write requirements/lock.txt.
set -euo pipefail
# shellcheck source=scripts/env.sh
source "$(dirname "$0")/env.sh"
_check_tools
tmp="$(mktemp -d)"
trap 'rm -rf "${tmp}"' EXIT
say "resolving requirements/direct.txt in a scratch venv"
"${PYTHON_BIN}" -m venv "${tmp}/venv"
"${tmp}/venv/bin/python" -m pip install --disable-pip-version-check -q -r "${WS_ROOT}/requirements/direct.txt"
{
  echo "# The full, resolved set of pinned packages installed by scripts/setup.sh."
  echo "# Generated from requirements/direct.txt by scripts/lock.sh; do not edit by hand."
  # Only real distributions (dist-info): some ROS wheels also carry egg-info of inner packages.
  "${tmp}/venv/bin/python" - <<'PY'
import importlib.metadata as md
rows = {}
for dist in md.distributions():
    if not str(getattr(dist, "_path", "")).endswith(".dist-info"):
        continue
    name = dist.metadata["Name"]
    if name.lower() not in ("pip", "setuptools"):
        rows[name.lower()] = f"{name}=={dist.version}"
print("\n".join(rows[k] for k in sorted(rows)))
PY
} >"${WS_ROOT}/requirements/lock.txt"
say "wrote requirements/lock.txt ($(grep -vc '^#' "${WS_ROOT}/requirements/lock.txt") packages)"
