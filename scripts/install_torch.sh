#!/usr/bin/env bash
# Install requirements.txt's torch pin, CPU build, into the Python PY: `scripts/install_torch.sh
# PY` (scripts/bootstrap.sh runs it for .venv; pip's output goes to logs/pip-torch.log, or
# TORCH_INSTALL_LOG).
#
# Where torch comes from, said before anything is downloaded:
#   1. a local CPU wheel of the pin for PY's Python and machine
#      (torch-<ver>+cpu-cpXY-cpXY-*<machine>.whl) in a local wheel folder, installed from its path.
#      The folders: TORCH_WHEEL_DIR (space-separated; empty = none) if set, else pip's own
#      find-links (PIP_FIND_LINKS if set, else pip's config; this machine's: /opt/wheels);
#   2. else the index TORCH_INDEX_URL, when the user gives one (a mirror of PyTorch's CPU index);
#   3. else PyTorch's CPU wheel index, https://download.pytorch.org/whl/cpu.
# Never PyPI's default torch, which on Linux is the multi-GB CUDA build. The later
# `pip install -r requirements.txt` finds the pin satisfied (torch==X matches X+cpu).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${1:?usage: scripts/install_torch.sh PYTHON}"
CPU_INDEX_URL="https://download.pytorch.org/whl/cpu"
LOG="${TORCH_INSTALL_LOG:-$ROOT/logs/pip-torch.log}"

say() { printf '[bootstrap] %s\n' "$*"; }
die() { printf '[bootstrap] ERROR: %s\n' "$*" >&2; exit 1; }

pin="$(grep -E '^torch==' "$ROOT/requirements.txt" | head -n1 | tr -d '[:space:]')"
[[ -n $pin ]] || die "requirements.txt has no torch==... pin"
version="${pin#torch==}"
pytag="$("$PY" -c 'import sys; print("cp%d%d" % sys.version_info[:2])')"
machine="$(uname -m)"
want="torch-$version+cpu-$pytag-$pytag-*$machine.whl"

if [[ -n ${TORCH_WHEEL_DIR+set} ]]; then
    dirs="$TORCH_WHEEL_DIR"; dirs_from="TORCH_WHEEL_DIR"
elif [[ -n ${PIP_FIND_LINKS+set} ]]; then
    dirs="$PIP_FIND_LINKS"; dirs_from="PIP_FIND_LINKS"
else
    dirs="$("$PY" -m pip config get global.find-links 2>/dev/null \
            || "$PY" -m pip config get install.find-links 2>/dev/null || true)"
    dirs_from="pip's find-links"
fi
wheel=""
for d in $dirs; do
    d="${d#file://}"
    [[ -d $d ]] || continue
    for w in "$d"/$want; do
        if [[ -f $w ]]; then wheel="$w"; break 2; fi
    done
done
where="${dirs:-none}"

pip=("$PY" -m pip install --disable-pip-version-check)
if [[ -n $wheel ]]; then
    say "pip: $pin, the local CPU wheel $wheel"
    cmd=("${pip[@]}" "$wheel")
elif [[ -n ${TORCH_INDEX_URL:-} ]]; then
    say "pip: $pin, CPU build downloaded from TORCH_INDEX_URL=$TORCH_INDEX_URL (no local" \
        "$want in $dirs_from: $where)"
    cmd=("${pip[@]}" --index-url "$TORCH_INDEX_URL" "$pin")
else
    say "pip: $pin, CPU build downloaded from PyTorch's CPU index $CPU_INDEX_URL (no local" \
        "$want in $dirs_from: $where; another index: TORCH_INDEX_URL=URL)"
    cmd=("${pip[@]}" --index-url "$CPU_INDEX_URL" "$pin")
fi
mkdir -p "$(dirname "$LOG")"
if ! "${cmd[@]}" >"$LOG" 2>&1; then
    tail -n 20 "$LOG" >&2
    die "could not install $pin (full log: $LOG; offline or behind a proxy?):" \
        "put the CPU wheel $want in a folder named by TORCH_WHEEL_DIR, or give a reachable" \
        "mirror of $CPU_INDEX_URL as TORCH_INDEX_URL"
fi
got="$("$PY" -W ignore - "$version" <<'PY'
import sys
import torch
print(torch.__version__)
sys.exit(0 if torch.__version__.split("+")[0] == sys.argv[1] and not torch.version.cuda else 1)
PY
)" || die "torch in $PY is not the CPU build of $version (found: ${got:-none})"
say "pip: torch $got installed (CPU build)"
