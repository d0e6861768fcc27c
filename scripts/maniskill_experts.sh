#!/usr/bin/env bash
# Expert data D+, grounded banks and reports for the four ManiSkill tasks (issue 7; paper
# Sec. 4.3-4.6, 5.2). One command: `bash scripts/maniskill_experts.sh [collect|ground|all]`.
# Collection of StackCube/PlaceSphere/LiftPegUpright needs mplib 0.1.1 with numpy<2:
# MP_PYTHON names that interpreter (docs/MANISKILL_EXPERTS.md). Writes results/maniskill/<task>/.
# Attempts longer than the task's training episode (TaskSpec.train_episode_steps: 50, and 70 for
# LiftPegUpright) are discarded. TASKS="StackCube-v1 ..." restricts collection to those tasks.
set -euo pipefail
cd "$(dirname "$0")/.."
step="${1:-all}"
MP_PYTHON="${MP_PYTHON:-/work/venv-mp/bin/python}"
SUCCESSES="${SUCCESSES:-60}"
FAILURES="${FAILURES:-20}"
SEED="${SEED:-0}"
out=results/maniskill
tasks=("PushCube-v1 pushcube" "StackCube-v1 stackcube" "PlaceSphere-v1 placesphere"
       "LiftPegUpright-v1 liftpegupright")

if [[ "$step" == collect || "$step" == all ]]; then
  for entry in "${tasks[@]}"; do
    read -r env bank <<<"$entry"
    [[ -n "${TASKS:-}" && " $TASKS " != *" $env "* ]] && continue
    python=python3
    [[ "$env" != PushCube-v1 ]] && python="$MP_PYTHON"
    PYTHONPATH="$PWD/python${PYTHONPATH:+:$PYTHONPATH}" "$python" -m video2stl.maniskill.experts \
      "$env" -o "$out/$bank/experts.h5" --successes "$SUCCESSES" --failures "$FAILURES" \
      --seed "$SEED"
  done
fi

if [[ "$step" == ground || "$step" == all ]]; then
  for entry in "${tasks[@]}"; do
    read -r env bank <<<"$entry"
    axis=z
    [[ "$bank" == liftpegupright ]] && axis=x
    video2stl ground "$bank" "$out/$bank/experts.h5" -o "$out/$bank/grounded_bank.json" \
      --upright-axis "$axis"
    video2stl filter "$out/$bank/grounded_bank.json" "$out/$bank/experts.h5"
    video2stl report "$out/$bank/grounded_bank.json" "$out/$bank/experts.h5" -o "$out/$bank"
  done
  # LiftPegUpright with Upright capped at the peg's tipping angle (paper Sec. 5.2).
  tip="$(python3 -m video2stl.maniskill.peg 2>/dev/null | tail -n 1)"
  tight="$out/liftpegupright/upright_tight"
  video2stl ground liftpegupright "$out/liftpegupright/experts.h5" --upright-axis x \
    --upright-max-deg "$tip" -o "$out/liftpegupright/grounded_bank_upright_tight.json"
  video2stl filter "$out/liftpegupright/grounded_bank_upright_tight.json" \
    "$out/liftpegupright/experts.h5"
  video2stl report "$out/liftpegupright/grounded_bank_upright_tight.json" \
    "$out/liftpegupright/experts.h5" -o "$tight"
  # PushCube with the first rules (docs/GROUNDING.md "Choices"), for the training ablation.
  first="$out/pushcube/grounded_bank_first_rules.json"
  video2stl ground pushcube "$out/pushcube/experts.h5" -o "$first" --static-samples terminal \
    --support-samples trajectory
  video2stl filter "$first" "$out/pushcube/experts.h5" --horizon-rule smallest --scale-quantile 0.5
  python3 scripts/maniskill_reward_choices.py --out "$out/reward_choices.md"
fi
