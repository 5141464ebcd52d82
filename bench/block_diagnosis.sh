#!/usr/bin/env bash
# The Block grasp diagnosis (docs/diagnosis.md): each intervention on EgoSpeedUp's data or
# training, 2 training seeds at the make paper budget, 50 held-out configurations each
# (100 paired trials, the same as runs/paper/block/eval/egospeedup). Resumable: a policy
# with its loss.png is done, an evaluation with its eval.json is not redone (FORCE_EVAL=1
# redoes them). Usage: bench/block_diagnosis.sh [NAME ...]   (default: every intervention)
set -euo pipefail
cd "$(dirname "$0")/.."
EXE=${EXE:-.venv/bin/egospeedup}
OUT=${OUT:-runs/diag/block}
STEPS=${STEPS:-6000}
TRIALS=${TRIALS:-50}
SEEDS=${SEEDS:-"0 1"}
DATA=data/block
mkdir -p "$OUT/logs"

# name | training file | tempo options | retime options | train options
INTERVENTIONS=(
  "ego_obs|egospeedup||--tempo TEMPO|--obs-spacing tempo"
  "egospeedup|egospeedup||--tempo TEMPO|"
  "ego_integrated|ego_integrated||--tempo TEMPO --window integrated|"
  "ego_ramp|ego_ramp||--tempo TEMPO --ramp 10|"
  "ego_shared|ego_shared|--share phase|--tempo TEMPO|"
  "nominal|nominal||--factor 1|"
  "ego_obs_linear|egospeedup||--tempo TEMPO|--obs-spacing tempo --obs-interp linear"
  "global2x_obs|global2x||--factor 2|--obs-spacing tempo"
)
want=("$@")

for spec in "${INTERVENTIONS[@]}"; do
  IFS='|' read -r name file topts ropts trainopts <<<"$spec"
  if ((${#want[@]})) && [[ ! " ${want[*]} " == *" $name "* ]]; then continue; fi
  tempo="$OUT/tempo.csv"
  if [[ -n "$topts" ]]; then tempo="$OUT/tempo_$name.csv"; fi
  [[ -f "$tempo" ]] || $EXE tempo $DATA/robot.h5 $DATA/human.csv -o "$tempo" $topts
  h5="$OUT/$file.h5"
  [[ -f "$h5" ]] || $EXE retime $DATA/robot.h5 ${ropts//TEMPO/$tempo} -o "$h5"
  pids=()
  for s in $SEEDS; do
    run="$OUT/policies/$name/seed$s"
    [[ -f "$run/loss.png" ]] && continue
    resume=(); [[ -f "$run/checkpoint.pt" ]] && resume=(--resume)
    $EXE train "$h5" -o "$OUT/policies/$name" --steps "$STEPS" --seed "$s" --seed-dirs \
      --threads 1 $trainopts "${resume[@]}" >"$OUT/logs/train_${name}_seed$s.log" 2>&1 &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p"; done
  ev="$OUT/eval/$name"
  if [[ ! -f "$ev/eval.json" || -n "${FORCE_EVAL:-}" ]]; then
    rm -rf "$ev"
    $EXE eval "$OUT/policies/$name" --task block --trials "$TRIALS" --workers 2 -o "$ev" \
      >"$OUT/logs/eval_$name.log" 2>&1
  fi
  echo "$name: $(grep -m1 "^$name" "$ev/table.md" 2>/dev/null || echo done)"
done
