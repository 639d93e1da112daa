#!/usr/bin/env bash
# Does a fresh, non-editable install run from any directory with no environment variable?
#
#   bash benchmarks/install/fresh_venv.sh python3.11 . benchmarks/results/install/py311.txt
#   bash benchmarks/install/fresh_venv.sh ~/.pyenv/versions/3.12.1/bin/python3.12 . \
#       benchmarks/results/install/py312_without_torch.txt --without-torch
#
# Full mode: venv, `pip install torch==2.13.0`, `pip install REPO` (not -e), then from an empty temporary
# directory with HOME there and ROBOT_NAV_* / PYTHONPATH unset: `robot-nav run --max-steps 20 --json`.
# --without-torch (for a Python whose only torch on PyPI is a CUDA build): every dependency but torch and
# the MiniLM package (it requires torch), `pip install --no-deps REPO`, then the commands that need no
# torch: `robot-nav drive --random 50` and `robot-nav scenes list`.
set -uo pipefail
py=$1; repo=$(cd "$2" && pwd); out=$(realpath -m "$3"); mode=${4:-full}
work=$(mktemp -d); home=$(mktemp -d)
mkdir -p "$(dirname "$out")"
log() { echo "$@" | tee -a "$out"; }
: > "$out"
dirty=$(git -C "$repo" status --porcelain --untracked-files=no | grep -q . && echo ", with uncommitted changes")
log "python: $("$py" --version 2>&1); repo commit: $(git -C "$repo" rev-parse --short HEAD)${dirty:-}; mode: $mode"
log "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
t0=$(date +%s)
"$py" -m venv "$work/venv"
pip=("$work/venv/bin/pip" install -q)
if [ "$mode" = "--without-torch" ]; then
    "${pip[@]}" "numpy>=1.26" "scipy>=1.11" "pybullet>=3.2.6" "pin>=3.0" "ruckig>=0.12" \
        "opencv-python-headless>=4.8" "trimesh>=4.0" "rerun-sdk>=0.24" "safetensors>=0.4" "fastdtw>=0.3.4" \
        "scikit-fmm>=2024.5" "shapely>=2.0" "mapbox_earcut>=1.0" "tqdm>=4.60" 2>&1 | grep -v "^WARNING: Location"
    log "dependencies rc=${PIPESTATUS[0]}"
    "${pip[@]}" --no-deps "$repo" 2>&1 | grep -v "^WARNING: Location"
else
    "${pip[@]}" torch==2.13.0 2>&1 | grep -v "^WARNING: Location"
    log "torch rc=${PIPESTATUS[0]}"
    "${pip[@]}" "$repo" 2>&1 | grep -v "^WARNING: Location"
fi
log "install rc=${PIPESTATUS[0]} in $(( $(date +%s) - t0 )) s"
run() {
    (cd "$home" && env -u ROBOT_NAV_ROOT -u ROBOT_NAV_SHARED -u ROBOT_NAV_CACHE -u PYTHONPATH HOME="$home" \
        "$work/venv/bin/robot-nav" "$@" --no-progress 2>&1 | grep -v "Loading weights\|pybullet build" | tail -4 | tee -a "$out")
}
t0=$(date +%s)
if [ "$mode" = "--without-torch" ]; then
    run drive --random 50 --seed 1 --json "$home/drive.json"; log "drive rc=${PIPESTATUS[0]}"
    (cd "$home" && env -u ROBOT_NAV_ROOT -u ROBOT_NAV_SHARED -u ROBOT_NAV_CACHE HOME="$home" \
        "$work/venv/bin/robot-nav" scenes list --split val_unseen | tail -1 | tee -a "$out")
    log "scenes list rc=${PIPESTATUS[0]}"
else
    run run --max-steps 20 --json "$home/run.json"; log "run rc=${PIPESTATUS[0]} in $(( $(date +%s) - t0 )) s"
    "$work/venv/bin/python" -c "import json,sys; d=json.load(open(sys.argv[1])); print('weights', d['weights'])" \
        "$home/run.json" | tee -a "$out"
fi
log "weights found at: $(cd "$home" && env -u ROBOT_NAV_ROOT -u PYTHONPATH HOME="$home" \
    "$work/venv/bin/python" -c 'import robot_nav.paths as p; print(p.weights_dir())' 2>&1)"
rm -rf "$work" "$home"
