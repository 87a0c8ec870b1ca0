#!/usr/bin/env bash
# Installs everything nge needs on a Debian machine, links it for cargo, builds nge and runs a short
# demo. Idempotent: a second run takes seconds. Everything heavy goes to a machine-level folder
# (NGE_HOME, default /opt/nge), so a fresh clone on the same machine reuses it.
#
#   scripts/setup.sh          install, build (release), run the demo into runs/quickstart/
#   scripts/setup.sh --deps   install and link only (what scripts/test.sh needs)
set -euo pipefail

NGE_HOME=${NGE_HOME:-/opt/nge}
VENV="$NGE_HOME/venv"
TORCH_VERSION=2.13.0
MUJOCO_VERSION=3.17.0
RERUN_VERSION=0.36.3
RAY_VERSION=2.60.0
PY_PKGS_NODEPS="torch==$TORCH_VERSION nvidia-cuda-runtime==13.0.96 nvidia-cuda-cupti==13.0.85"
PY_PKGS="mujoco==$MUJOCO_VERSION rerun-sdk==$RERUN_VERSION ray==$RAY_VERSION"
DEBIAN_PKGS="build-essential pkg-config ca-certificates libmujoco-samples libgl1 libegl1 libosmesa6 fonts-dejavu-core chromium procps slurm-wlm munge"
STAMP="$VENV/.nge-stamp"
STAMP_TEXT="$PY_PKGS_NODEPS $PY_PKGS"

cd "$(dirname "$0")/.."
step() { printf '==> %s\n' "$*"; }
fail() { printf 'scripts/setup.sh: %s\n' "$*" >&2; exit 1; }

debian_packages() {
  local missing=()
  for p in $DEBIAN_PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  step "installing Debian packages: ${missing[*]}"
  command -v apt-get >/dev/null || fail "apt-get not found: this script needs Debian or Ubuntu"
  local sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -q || fail "apt-get update failed"
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${missing[@]}" || fail "apt-get install ${missing[*]} failed"
}

python_venv() {
  if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$STAMP_TEXT" ]; then return 0; fi
  step "installing torch $TORCH_VERSION (CPU libraries), mujoco $MUJOCO_VERSION, rerun-sdk $RERUN_VERSION, ray $RAY_VERSION into $VENV"
  mkdir -p "$NGE_HOME" || fail "cannot create $NGE_HOME (set NGE_HOME to a writable folder)"
  if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV" || fail "python3 -m venv failed (install python3-venv)"
  fi
  "$VENV/bin/pip" install -q --upgrade pip || fail "pip upgrade failed"
  # shellcheck disable=SC2086
  "$VENV/bin/pip" install -q $PY_PKGS || fail "pip install mujoco rerun-sdk ray failed"
  # torch's CUDA dependencies are left out on purpose: libtorch_cpu needs only cudart and cupti.
  # Installed last, so pip's check of the other packages never sees torch's missing (unneeded)
  # dependencies.
  # shellcheck disable=SC2086
  "$VENV/bin/pip" install -q --no-deps $PY_PKGS_NODEPS || fail "pip install torch failed"
  step "installed: $PY_PKGS; torch $TORCH_VERSION without its CUDA dependencies (nge uses only libtorch_cpu)"
  "$VENV/bin/rerun" analytics disable >/dev/null 2>&1 || true
  printf '%s' "$STAMP_TEXT" > "$STAMP"
}

link_deps() {
  local site torch mujoco
  site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])') || fail "venv python is broken"
  torch="$site/torch"; mujoco="$site/mujoco/libmujoco.so.$MUJOCO_VERSION"
  [ -f "$torch/lib/libtorch_cpu.so" ] || fail "$torch/lib/libtorch_cpu.so missing: remove $STAMP and rerun"
  [ -f "$mujoco" ] || fail "$mujoco missing: remove $STAMP and rerun"
  mkdir -p .deps/mujoco "$NGE_HOME/bin"
  ln -sfn "$torch" .deps/torch
  ln -sfn "$mujoco" .deps/mujoco/libmujoco.so
  ln -sfn "$VENV/bin/rerun" "$NGE_HOME/bin/rerun"
  ln -sfn "$VENV/bin/python" "$NGE_HOME/bin/python"
}

# Public hand designs the experiments and tests compare against: the MJCF files of the gymnasium
# and dm_control wheels from PyPI, unpacked (not installed: only their XML is used).
PUBLIC_ROBOTS="$NGE_HOME/public-robots"
public_robots() {
  [ -f "$PUBLIC_ROBOTS/.stamp" ] && return 0
  step "unpacking public MuJoCo robots (gymnasium 1.4.0, dm_control 1.0.52 wheels) into $PUBLIC_ROBOTS"
  local tmp; tmp=$(mktemp -d)
  "$VENV/bin/pip" download -q --no-deps gymnasium==1.4.0 dm_control==1.0.52 -d "$tmp" \
    || fail "pip download gymnasium dm_control failed"
  mkdir -p "$PUBLIC_ROBOTS"
  "$VENV/bin/python" - "$tmp" "$PUBLIC_ROBOTS" <<'PY' || fail "unpacking the public robots failed"
import pathlib, sys, zipfile
src, dst = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
for wheel in src.glob("*.whl"):
    with zipfile.ZipFile(wheel) as z:
        for name in z.namelist():
            for prefix, to in (("gymnasium/envs/mujoco/assets/", "gymnasium"), ("dm_control/suite/", "dm_control")):
                rest = name[len(prefix):]
                if name.startswith(prefix) and rest.endswith(".xml"):
                    out = dst / to / rest
                    out.parent.mkdir(parents=True, exist_ok=True)
                    out.write_bytes(z.read(name))
PY
  rm -rf "$tmp"
  touch "$PUBLIC_ROBOTS/.stamp"
}

rust_toolchain() {
  command -v cargo >/dev/null || fail "cargo not found: install Rust 1.95 or newer (rustup)"
  if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
    command -v rustup >/dev/null && rustup component add rustfmt clippy >/dev/null 2>&1 || true
  fi
}

demo() {
  step "building nge (release; the first build takes about 15 minutes on 2 cores)"
  cargo build --release --locked || fail "cargo build failed"
  local nge; nge="$(cargo metadata --format-version 1 --no-deps | "$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/nge"
  mkdir -p runs/quickstart
  step "demo: check and mutate the bundled fish, then evolve fish briefly into runs/quickstart/fish-evolve"
  "$nge" check assets/fish.xml
  "$nge" mutate assets/fish.xml --op random --count 5 --seed 1 -o runs/quickstart/fish-mutant.xml
  "$nge" rollout runs/quickstart/fish-mutant.xml --task fish --policy random --episodes 2
  local run=runs/quickstart/fish-evolve
  local resume=(); [ -f "$run/run.toml" ] && resume=(--resume)
  "$nge" evolve --task fish --population 6 --envs 4 --generations 3 --minibatch 512 --epochs 4 \
    --out "$run" "${resume[@]}"
  "$nge" export "$run" --best -o runs/quickstart/best-fish.xml --policy-out runs/quickstart/best-fish-policy
  "$nge" replay runs/quickstart/best-fish.xml --task fish --policy runs/quickstart/best-fish-policy \
    -o runs/quickstart/best-fish.rrd
  echo "open the search with: $nge view $run   (or: $nge view runs/quickstart/best-fish.rrd)"
  step "done: see runs/quickstart/"
}

debian_packages
python_venv
link_deps
public_robots
rust_toolchain
if [ "${1:-}" != "--deps" ]; then demo; fi
