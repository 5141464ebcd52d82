#!/usr/bin/env bash
# The Block grasp diagnosis (docs/diagnosis.md): each intervention on EgoSpeedUp's data or
# training, 2 training seeds at the make paper budget, 50 held-out configurations each
# (100 paired trials, the same as runs/paper/block/eval/egospeedup). Resumable: a policy
# with its loss.png is done, an evaluation with its eval.json is not redone (FORCE_EVAL=1
# redoes them). JOBS (default 2) training processes run side by side, one thread each.
# SEEDS="2" EVAL=eval_seed2 trains and evaluates a further training seed on its own
# (`egospeedup merge-evals` pools it with seeds 0-1 into OUT/eval3/).
# Usage: bench/block_diagnosis.sh [NAME ...]   (default: every intervention)
#        bench/block_diagnosis.sh --exec     Nominal's seed 2 at EgoSpeedUp's tempo (each history)
#        bench/block_diagnosis.sh --report   the chunked replay check of every training file
#        made, then OUT/report/ (egospeedup report --against egospeedup over OUT/eval/*) and,
#        where a third training seed was evaluated (OUT/eval3/, seeds 0-2; OUT/eval_seed2/
#        pooled into it by merge-evals), OUT/report3/.
set -euo pipefail
cd "$(dirname "$0")/.."
EXE=${EXE:-.venv/bin/egospeedup}
OUT=${OUT:-runs/diag/block}
STEPS=${STEPS:-6000}
TRIALS=${TRIALS:-50}
SEEDS=${SEEDS:-"0 1"}
JOBS=${JOBS:-2}
EVAL=${EVAL:-eval}
DATA=data/block
mkdir -p "$OUT/logs"

# name | training file | tempo options | retime options | train options
INTERVENTIONS=(
  "egospeedup_obs|egospeedup||--tempo TEMPO|--obs-spacing tempo"
  "egospeedup|egospeedup||--tempo TEMPO|"
  "ego_integrated|ego_integrated||--tempo TEMPO --window integrated|"
  "ego_ramp|ego_ramp||--tempo TEMPO --ramp 10|"
  "ego_shared|ego_shared|--share phase|--tempo TEMPO|"
  "ego_ramp_obs|ego_ramp||--tempo TEMPO --ramp 10|--obs-spacing tempo"
  "nominal|nominal||--factor 1|"
  "egospeedup_obs_linear|egospeedup||--tempo TEMPO|--obs-spacing tempo --obs-interp linear"
  "global2x_obs|global2x||--factor 2|--obs-spacing tempo"
  "ego_shared_obs|ego_shared|--share phase|--tempo TEMPO|--obs-spacing tempo"
  "ego_single|egospeedup||--tempo TEMPO|--obs-steps 1"
  "ego_resampled|ego_resampled||--tempo TEMPO --resample|"
)
want=("$@")

if [[ "${1:-}" == "--exec" ]]; then
  # The execution-time rows on the third training seed: Nominal's seed 2 (trained here
  # like Table I's seeds 0-1) executed at 1x and at EgoSpeedUp's phase tempo with each
  # history (pooled with Table I's exec_* evaluations of seeds 0-1 by --report).
  [[ -f "$OUT/tempo.csv" ]] || $EXE tempo $DATA/robot.h5 $DATA/human.csv -o "$OUT/tempo.csv"
  for spec in "exec_1x_rec|1|recorded" "exec_ego_rec|TEMPO|recorded" \
      "exec_ego_interp|TEMPO|interpolated" "exec_ego_sub|TEMPO|substep"; do
    IFS='|' read -r label v history <<<"$spec"
    ev="$OUT/eval_seed2/$label"
    [[ -f "$ev/eval.json" && -z "${FORCE_EVAL:-}" ]] && continue
    $EXE eval "$OUT/policies/nominal/seed2" --task block --trials "$TRIALS" --workers 2 \
      --exec-tempo "${v//TEMPO/$OUT/tempo.csv}" --exec-history "$history" --label "$label" \
      -o "$ev" --force >"$OUT/logs/eval_seed2_$label.log" 2>&1
    echo "$(grep -m1 "| $label |" "$ev/table.md")"
  done
  exit 0
fi

if [[ "${1:-}" == "--report" ]]; then
  for h5 in "$OUT"/*.h5; do
    # a time-resampled file (retime --resample) holds no chunks to replay: skip it
    ${PY:-.venv/bin/python} -c "import h5py, sys; d = h5py.File(sys.argv[1])['data']; \
sys.exit(0 if 'action_chunks' in d[next(iter(d))] else 1)" "$h5" || continue
    ks="8"; [[ "$(basename "$h5")" == egospeedup.h5 ]] && ks="4 8 16"
    for k in $ks; do
      rp="$OUT/replay/$(basename "$h5" .h5)_k$k"
      [[ -f "$rp/eval.json" ]] || $EXE eval --task block --replay "$h5" --action-steps $k -o "$rp" >/dev/null
    done
  done
  ${PY:-.venv/bin/python} - "$OUT" <<'PY'
import json, sys
from pathlib import Path
from egospeedup.eval.report import render
out = Path(sys.argv[1]); rows = []
def order(f):
    name, k = f.parent.name.rsplit("_k", 1)
    return (name, int(k))
for f in sorted((out / "replay").glob("*/eval.json"), key=order):
    r = json.loads(f.read_text()); s = r["summary"]; c = r["provenance"]["config"]
    name = f.parent.name.rsplit("_k", 1)[0]
    rows.append([name, c["action_steps"], c["window"], f"{s['successes']}/{s['trials']}",
                 "-" if s["mean_time"] is None else f"{s['mean_time']:.2f}",
                 *[str(v) for v in s["failures"].values()]])
kinds = list(s["failures"])
text = render(["training file", "K", "window", "succ.", "mean (s)", *kinds], rows,
              title="block: chunked open-loop replay of the training targets",
              notes=["Each demonstration replayed from its recorded initial state as a chunked "
                     "policy executes its targets (`eval --replay FILE --action-steps K`)."],
              markdown=True)
(out / "report").mkdir(parents=True, exist_ok=True)
(out / "report" / "replay.md").write_text(text, encoding="utf-8")
print(f"wrote {out / 'report' / 'replay.md'}")
PY
  # seeds evaluated apart, pooled: OUT/eval/<name> (seeds 0-1; for the execution-time
  # rows, Table I's Nominal executed: runs/paper/block/eval/<name>) + OUT/eval_seed2/<name>
  for ev2 in "$OUT"/eval_seed2/*/; do
    name=$(basename "$ev2")
    first="$OUT/eval/$name"; [[ -f "$first/eval.json" ]] || first="runs/paper/block/eval/$name"
    [[ -f "$OUT/eval3/$name/eval.json" && -z "${FORCE_EVAL:-}" ]] ||
      $EXE merge-evals "$first" "$ev2" -o "$OUT/eval3/$name" --force >/dev/null
  done
  $EXE report "$OUT"/eval/* -o "$OUT/report" --against egospeedup --force >/dev/null
  echo "wrote $OUT/report/ (against_egospeedup.md, grasp.md, table1.md, ...)"
  if [[ -d "$OUT/eval3" ]]; then  # the third training seed of the main comparison
    $EXE report "$OUT"/eval3/* -o "$OUT/report3" --against egospeedup --force >/dev/null
    echo "wrote $OUT/report3/"
  fi
  exit 0
fi

# 1. the training files; 2. every (intervention, seed) training, JOBS at a time;
# 3. one evaluation per intervention, over the seeds it trained.
names=()
for spec in "${INTERVENTIONS[@]}"; do
  IFS='|' read -r name file topts ropts trainopts <<<"$spec"
  if ((${#want[@]})) && [[ ! " ${want[*]} " == *" $name "* ]]; then continue; fi
  names+=("$name")
  tempo="$OUT/tempo.csv"
  if [[ -n "$topts" ]]; then tempo="$OUT/tempo_$name.csv"; fi
  [[ -f "$tempo" ]] || $EXE tempo $DATA/robot.h5 $DATA/human.csv -o "$tempo" $topts
  h5="$OUT/$file.h5"
  [[ -f "$h5" ]] || $EXE retime $DATA/robot.h5 ${ropts//TEMPO/$tempo} -o "$h5"
done

running=0
for spec in "${INTERVENTIONS[@]}"; do
  IFS='|' read -r name file topts ropts trainopts <<<"$spec"
  [[ " ${names[*]} " == *" $name "* ]] || continue
  for s in $SEEDS; do
    run="$OUT/policies/$name/seed$s"
    [[ -f "$run/loss.png" ]] && continue
    resume=(); [[ -f "$run/checkpoint.pt" ]] && resume=(--resume)
    if ((running >= JOBS)); then wait -n; running=$((running - 1)); fi
    echo "train $name seed $s"
    $EXE train "$OUT/$file.h5" -o "$OUT/policies/$name" --steps "$STEPS" --seed "$s" \
      --seed-dirs --threads 1 $trainopts "${resume[@]}" >"$OUT/logs/train_${name}_seed$s.log" 2>&1 &
    running=$((running + 1))
  done
done
wait

for name in "${names[@]}"; do
  ev="$OUT/$EVAL/$name"
  runs=()
  for s in $SEEDS; do runs+=("$OUT/policies/$name/seed$s"); done
  if [[ ! -f "$ev/eval.json" || -n "${FORCE_EVAL:-}" ]]; then
    rm -rf "$ev"
    if ((${#runs[@]} == 1)); then src="${runs[0]}"; else
      src="$OUT/policies/$name"; fi
    $EXE eval "$src" --task block --trials "$TRIALS" --workers 2 -o "$ev" --label "$name" \
      >"$OUT/logs/${EVAL}_$name.log" 2>&1
  fi
  echo "$(grep -m1 "| $name |" "$ev/table.md" 2>/dev/null || echo "$name: no table")"
done
