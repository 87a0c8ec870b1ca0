#!/usr/bin/env bash
# Ablations of the graph networks on the cheetah asset, 100k steps, PPO 512 x 4
# (docs/BENCHMARKS.md, "What makes a graph policy learn"). (env: SEEDS, OUT, JOBS, NGE)
source "$(dirname "$0")/common.sh"
POL="$ROOT/scripts/experiments/policy.sh"
CFG="$OUT/ablations"; mkdir -p "$CFG"
FAST=(--minibatch 512 --epochs 4)
conf() { printf '%b' "$2" > "$CFG/$1.toml"; echo "$CFG/$1.toml"; }
A=assets/cheetah.xml
# NerveNet++: the reference network and one change at a time.
"$POL" abl-nervenet "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}"
"$POL" abl-nervenet-prop3 "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" --net-config "$(conf prop3 'propagation = 3\n')"
"$POL" abl-nervenet-prop3-ff "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf prop3ff 'propagation = 3\ncarry = false\n')"
"$POL" abl-nervenet-value "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf value 'separate_value = true\n')"
"$POL" abl-nervenet-std1 "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf std1 'init_log_std = -1.0\n')"
"$POL" abl-nervenet-gain1 "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf gain1 'output_gain = 1.0\n')"
"$POL" abl-nervenet-bptt1 "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" --bptt 1
"$POL" abl-nervenet-lr1e-3 "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" --lr 1e-3
"$POL" abl-nervenet-fixedlr "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" --target-kl 0
"$POL" abl-nervenet-global "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf global 'global_context = true\n')"
"$POL" abl-nervenet-neighbour "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf neighbour 'neighbour_obs = true\n')"
"$POL" abl-nervenet-value-global-neighbour "$ROOT/$A" cheetah 100000 --net nervenet "${FAST[@]}" \
  --net-config "$(conf vgn 'separate_value = true\nglobal_context = true\nneighbour_obs = true\n')"
# The transformer over observations (attention every step), and the hypernetwork's contexts.
"$POL" abl-transformer "$ROOT/$A" cheetah 100000 --net transformer "${FAST[@]}"
"$POL" abl-hyper "$ROOT/$A" cheetah 100000 --net hyper "${FAST[@]}"
"$POL" abl-hyper-nofourier "$ROOT/$A" cheetah 100000 --net hyper "${FAST[@]}" \
  --net-config "$(conf nofourier 'fourier = 0.0\n')"
"$POL" abl-hyper-context2 "$ROOT/$A" cheetah 100000 --net hyper "${FAST[@]}" \
  --net-config "$(conf context2 'context_layers = 2\n')"
"$POL" abl-hyper-fixedlr "$ROOT/$A" cheetah 100000 --net hyper "${FAST[@]}" --target-kl 0
"$POL" abl-hyper-sharedvalue "$ROOT/$A" cheetah 100000 --net hyper "${FAST[@]}" \
  --net-config "$(conf sharedvalue 'separate_value = false\n')"
# The decisive switches again on the walker asset.
W=assets/walker.xml
"$POL" ablw-nervenet "$ROOT/$W" walker 100000 --net nervenet "${FAST[@]}"
"$POL" ablw-nervenet-value "$ROOT/$W" walker 100000 --net nervenet "${FAST[@]}" --net-config "$CFG/value.toml"
"$POL" ablw-nervenet-global "$ROOT/$W" walker 100000 --net nervenet "${FAST[@]}" --net-config "$CFG/global.toml"
"$POL" ablw-nervenet-neighbour "$ROOT/$W" walker 100000 --net nervenet "${FAST[@]}" --net-config "$CFG/neighbour.toml"
"$POL" ablw-nervenet-fixedlr "$ROOT/$W" walker 100000 --net nervenet "${FAST[@]}" --target-kl 0
"$POL" ablw-hyper "$ROOT/$W" walker 100000 --net hyper "${FAST[@]}"
"$POL" ablw-hyper-fixedlr "$ROOT/$W" walker 100000 --net hyper "${FAST[@]}" --target-kl 0
python3 "$ROOT/scripts/experiments/policy_table.py" "$OUT"/policy/abl-* "$OUT"/policy/ablw-*
