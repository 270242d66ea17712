#!/usr/bin/env bash
# Reproduces the README's results table: every scenario, every controller, same plant.
#   bash scenes/results.sh [path/to/armop]      (default: build/server/armop)
# Prints a Markdown table of max / RMS end-effector error (eq. 33) and max |u|.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
armop=${1:-$here/../build/server/armop}
scene=$here/powercube-2dof
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Controller variants that are scene settings rather than flags: each extends the scene it runs on.
variant() {  # variant <name> <base scene> <control yaml lines...>
  local name=$1 base=$2; shift 2
  { echo "extends: $base"; echo "name: $name"; echo "control:"; printf '  %s\n' "$@"; } > "$work/$name-$(basename "$base")"
  echo "$work/$name-$(basename "$base")"
}

"$armop" plan --scene "$scene/scene.yaml" --svg "$scene/scenario1.svg" --path-id scenario1 \
  --duration 10 --out "$work/s1.csv" > /dev/null
"$armop" plan --scene "$scene/scene.yaml" --from 0.6,0.2 --to 0.0,1.0636 --duration 10 \
  --out "$work/s2.csv" > /dev/null

run() {  # run <label> <scene> <traj> <flags...>
  local label=$1 sc=$2 traj=$3; shift 3
  local out
  if out=$("$armop" simulate --scene "$sc" --traj "$traj" "$@" --out "$work/log.csv" 2>&1); then :; fi
  local err u stop
  err=$(echo "$out" | sed -n 's/.*max \([0-9.]*\) mm, RMS \([0-9.]*\) mm.*/\1 \/ \2/p' | head -1)
  u=$(echo "$out" | sed -n 's/.*max |u| \([0-9.]*\) A, constrained steps \([0-9]*\).*/\1 (\2 constrained)/p')
  # A run the scene's safe_stop: ended (as on the arm): its error up to the stop, and why.
  stop=$(echo "$out" | sed -n 's/.* \([0-9]*\) steps, STOPPED: \(.*\)$/, stopped after \1 steps: \2/p' | head -1)
  printf '| %s | %s%s | %s |\n' "$label" "${err:-failed}" "$stop" "${u:-}"
}

# armop's default until issue 8 (stage terminal weight, disturbance through the increments, the
# model's friction, Q on velocities 10, R 1): every row but the last of each table runs on it, so
# those rows stay as they were.
legacy() {  # legacy <scene> [extra control lines...] (estimator keys last, indented)
  local sc=$1; shift
  variant "legacy" "$sc" "terminal_cost: stage" "disturbance_rejection: predicted" \
    "model_friction_scale: 1.0" "$@"
}

# armop's default of issue 8 (position weight 10000, R 1.5, the encoder's velocity steps trusted
# at 0.04 rad/s): the row before last of each table.
issue8() {  # issue8 <scene>
  variant "issue8" "$1" "Q: [10000, 10000, 3000, 3000]" "R: [1.5, 1.5]" "estimator:" \
    "  velocity_noise: 0.04"
}

table() {  # table <title> <scene> <traj> <legacy scene>
  local title=$1 new=$2 traj=$3 sc=$4
  local q100 kf
  q100=$(variant q100 "$sc" "Q: [10000, 10000, 10, 10]" "state_estimate: encoder" "offset_free: false")
  kf=$(variant kf "$sc" "Q: [10000, 10000, 10, 10]" "state_estimate: kalman" "offset_free: false")
  echo
  echo "**$title**"
  echo
  echo "| controller | max / RMS error [mm] | max abs u [A] |"
  echo "|---|---|---|"
  run "ff (feed-forward only)" "$sc" "$traj" --controller ff
  run "pid + ff (anti-windup)" "$sc" "$traj" --controller pid
  run "mpc-frozen, cost (22) read literally (l = k..k+N-1)" "$sc" "$traj" --controller mpc --paper \
    --prediction frozen --cost-indexing printed
  run "mpc-frozen (paper; states k+1..k+N)" "$sc" "$traj" --controller mpc --paper --prediction frozen
  run "mpc-varying (paper weights)" "$sc" "$traj" --controller mpc --paper --prediction varying
  run "+ Q x100" "$q100" "$traj" --controller mpc --prediction varying
  run "+ Kalman velocity" "$kf" "$traj" --controller mpc --prediction varying
  run "+ offset-free (armop default before issue 8)" "$sc" "$traj" --controller mpc
  if [ "${5:-}" = "same" ]; then  # a scene the retuning left as it was (200 ms)
    run "+ Riccati terminal cost, d feedforward, robust tuning = armop default" "$new" "$traj" \
      --controller mpc
    return
  fi
  run "+ Riccati terminal cost, d feedforward, robust tuning (armop default of issue 8)" \
    "$(issue8 "$new")" "$traj" --controller mpc
  run "+ position weight x10, R 2.5, velocity steps trusted less = armop default" "$new" "$traj" \
    --controller mpc
}

legacy20=$(legacy "$scene/scene.yaml" "Q: [10000, 10000, 10, 10]" "R: [1, 1]" \
  "estimator:" "  initial_disturbance: 1.0" "  velocity_noise: 0.04")
legacy200=$(legacy "$scene/scene-200ms.yaml" "R: [0.3, 0.3]" \
  "estimator:" "  initial_disturbance: 1.0" "  acceleration_noise: 5.0")
legacy_tight=$(legacy "$scene/scene-tight-current.yaml" "Q: [10000, 10000, 10, 10]" "R: [1, 1]" \
  "estimator:" "  initial_disturbance: 1.0" "  velocity_noise: 0.04")
table "Scenario 1: drawn path, 20 ms" "$scene/scene.yaml" "$work/s1.csv" "$legacy20"
table "Scenario 2: point to point, 20 ms" "$scene/scene.yaml" "$work/s2.csv" "$legacy20"
table "Scenario 2 at 200 ms (scene-200ms.yaml)" "$scene/scene-200ms.yaml" "$work/s2.csv" "$legacy200" same
table "Scenario 1, joint-1 current limited (scene-tight-current.yaml)" "$scene/scene-tight-current.yaml" "$work/s1.csv" "$legacy_tight"
echo
echo "Ideal plant (no mismatch), scenario 2, 20 ms:"
echo
echo "| controller | max / RMS error [mm] | max abs u [A] |"
echo "|---|---|---|"
run "mpc-frozen (paper)" "$scene/scene.yaml" "$work/s2.csv" --paper --prediction frozen --ideal-plant
run "mpc-varying (paper weights)" "$scene/scene.yaml" "$work/s2.csv" --paper --prediction varying --ideal-plant
run "armop default before issue 8" "$legacy20" "$work/s2.csv" --ideal-plant
run "armop default" "$scene/scene.yaml" "$work/s2.csv" --ideal-plant

# Vision feedback (issue 12): the loop closed through the synthetic camera's pixels (vision), or
# encoders corrected by the camera (fused). Ground truth = the plant's link angles.
plant_offsets() {  # plant_offsets <base scene> <deg>: the base with joint offsets on both joints
  local out="$work/offsets-$2-$(basename "$1")"
  { echo "extends: $1"; echo "name: offsets"; echo "plant:"; echo "  joint_offsets_deg: [$2, $2]"; } > "$out"
  echo "$out"
}
vrun() {  # vrun <label> <scene> <traj> <flags...>
  local label=$1 sc=$2 traj=$3; shift 3
  local out
  if out=$("$armop" simulate --scene "$sc" --traj "$traj" "$@" --out "$work/log.csv" 2>&1); then :; fi
  local err truth dev
  err=$(echo "$out" | sed -n 's/.*max \([0-9.]*\) mm, RMS \([0-9.]*\) mm.*/\1 \/ \2/p' | head -1)
  truth=$(echo "$out" | sed -n 's/.*true tool error.*: max \([0-9.]*\) mm, RMS \([0-9.]*\) mm.*/\1 \/ \2/p')
  dev=$(echo "$out" | sed -n 's/.*max |dalpha| \([0-9.]*\) deg, |dbeta| \([0-9.]*\) deg.*/\1 \/ \2/p')
  stop=$(echo "$out" | sed -n 's/.* \([0-9]*\) steps, STOPPED: \(.*\)$/, stopped after \1 steps: \2/p' | head -1)
  printf '| %s | %s | %s%s | %s |\n' "$label" "${err:-failed}" "${truth:-failed}" "$stop" "${dev:--}"
}
vtable() {  # vtable <title> <scene> <traj> <predictions...>
  local title=$1 sc=$2 traj=$3; shift 3
  echo
  echo "**$title**"
  echo
  echo "| feedback, prediction | measured max / RMS [mm] | true max / RMS [mm] | eq. 35 max dalpha / dbeta [deg] |"
  echo "|---|---|---|---|"
  for pred in "$@"; do
    for fb in encoder vision fused; do vrun "$fb, $pred" "$sc" "$traj" --feedback "$fb" --prediction "$pred"; done
  done
}
echo
echo "Vision feedback, scenario 2, default controller (armop simulate --feedback):"
vtable "Scenario 2 at 200 ms (scene-200ms.yaml)" "$scene/scene-200ms.yaml" "$work/s2.csv" frozen varying
vtable "Scenario 2 at 20 ms" "$scene/scene.yaml" "$work/s2.csv" frozen varying
vtable "Scenario 2 at 20 ms, joint offsets 0.2 deg" "$(plant_offsets "$scene/scene.yaml" 0.2)" "$work/s2.csv" varying
vtable "Scenario 2 at 20 ms, joint offsets 0.2 deg, armop default of issue 8" "$(plant_offsets "$(issue8 "$scene/scene.yaml")" 0.2)" "$work/s2.csv" varying
vtable "Scenario 2 at 20 ms, joint offsets 0.2 deg, armop default before issue 8" "$(plant_offsets "$legacy20" 0.2)" "$work/s2.csv" varying

# The MPC's prediction over the camera's latency (control.latency_prediction; default model).
latency_table() {  # latency_table <title> <scene> <prediction>
  local title=$1 sc=$2 pred=$3
  echo
  echo "**$title**"
  echo
  echo "| vision, latency prediction | measured max / RMS [mm] | true max / RMS [mm] | eq. 35 max dalpha / dbeta [deg] |"
  echo "|---|---|---|---|"
  for how in none velocity model; do
    vrun "$how" "$(variant "latency-$how" "$sc" "latency_prediction: $how")" "$work/s2.csv" \
      --feedback vision --prediction "$pred"
  done
}
latency_table "Scenario 2 at 20 ms, time-varying, vision" "$scene/scene.yaml" varying
latency_table "Scenario 2 at 20 ms, frozen, vision" "$scene/scene.yaml" frozen
latency_table "Scenario 2 at 20 ms, frozen, vision, armop default of issue 8" "$(issue8 "$scene/scene.yaml")" frozen
latency_table "Scenario 2 at 200 ms (scene-200ms.yaml), time-varying, vision" "$scene/scene-200ms.yaml" varying
