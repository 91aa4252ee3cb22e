#!/usr/bin/env bash
# SAC variant screens (docs/results/sac-variants.md): one seed each, 2x10^4 steps, then the
# first 40 test objects x 1 repetition with the protocol's episode seeds.  Resumable: finished runs and
# screens are skipped, interrupted runs resume from their checkpoint.  ~10 min per run on one core.
#   bash scripts/screen_sac_variants.sh            # all of them (about 1.5 h on one core)
#   bash scripts/screen_sac_variants.sh s3_range02 # only the named tags
set -euo pipefail
cd "$(dirname "$0")/.."
RES="--action-mode residual --observe-phase --kt-scale 0.01 --train-mode place --success-bonus 200 --actor-init-log-std -1.5"
FINGERS="--actor-warmup-steps 5000 --task-set residual.h_range_m=0 --task-set residual.phi_range_rad=0"
declare -A FLAGS=(
  [s3_range02]="--task-set scene.gripper.command_min_rad=-0.2 --task-set scene.gripper.command_max_rad=0.2"
  [s3_rscale005]="--reward-scale 0.05"
  [s3_abs_place_b200]="--kt-scale 0.01 --train-mode place --success-bonus 200"
  [s3_res_place_b200]="$RES"
  [s3_resf_place_b200_warm5k]="$RES $FINGERS"
  [s3_res_place_b200_60k]="$RES --steps 60000"
  [s3_resf_place_b200_warm5k_60k]="$RES $FINGERS --steps 60000"
)
ORDER=(s3_res_place_b200 s3_range02 s3_rscale005 s3_abs_place_b200 s3_resf_place_b200_warm5k
       s3_res_place_b200_60k s3_resf_place_b200_warm5k_60k)
TAGS=("${@:-${ORDER[@]}}")
for tag in "${TAGS[@]}"; do
  [[ -n "${FLAGS[$tag]+x}" ]] || { echo "unknown tag $tag; known: ${ORDER[*]}" >&2; exit 2; }
  out=runs/sac/$tag/seed0
  if [[ $tag == *_60k && ! -e $out ]]; then  # the longer runs continue their 2x10^4-step run
    src=runs/sac/${tag%_60k}/seed0
    [[ -f $src/final.pt ]] || { echo "$tag continues the finished run $src: train that first" >&2; exit 2; }
    mkdir -p "$(dirname "$out")" && cp -r "$src" "$out" && rm -f "$out/final.pt" "$out/summary.json"
  fi
  if [[ ! -f $out/final.pt ]]; then
    resume=(); [[ -f $out/checkpoint.pt ]] && resume=(--resume)
    echo "[$(date +%T)] train $tag"
    # shellcheck disable=SC2086  # FLAGS entries are word lists
    multifinger train --algo sac --seed 0 --no-progress --out "$out" ${FLAGS[$tag]} "${resume[@]}"
  fi
  echo "[$(date +%T)] screen $tag"
  multifinger evaluate --policy sac --checkpoint "$out/final.pt" --repeats 1 --limit 40 \
      --out "runs/sac/eval/screen_${tag}_seed0" | tail -2
done
