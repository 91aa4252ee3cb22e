#!/usr/bin/env bash
# SAC variant screens (docs/results/sac-variants.md): one seed each, 2x10^4 steps, then the
# first 40 test objects x 1 repetition with the protocol's episode seeds.  Resumable: finished runs and
# screens are skipped, interrupted runs resume from their checkpoint.  ~10 min per run on one core.
# A variant is a recipe of configs/ (NAME.yaml); NAME-60k continues the finished NAME run to 6x10^4 steps.
#   bash scripts/screen_sac_variants.sh                    # the default list (about 1.5 h on one core)
#   bash scripts/screen_sac_variants.sh command-range-0.2  # only the named variants (any recipe of configs/)
set -euo pipefail
cd "$(dirname "$0")/.."
ORDER=(place-mode-bonus200-residual command-range-0.2 reward-scale-0.05 place-mode-bonus200-absolute
       place-mode-bonus200-residual-fingers-warmup place-mode-bonus200-residual-60k
       place-mode-bonus200-residual-fingers-warmup-60k)
TAGS=("${@:-${ORDER[@]}}")
for tag in "${TAGS[@]}"; do
  name=${tag%-60k} steps=20000
  [[ $tag == *-60k ]] && steps=60000
  config=configs/$name.yaml
  [[ -f $config ]] || { echo "no recipe $config for $tag; the recipes: $(ls configs)" >&2; exit 2; }
  out=runs/sac/$tag/seed0
  if [[ $tag == *-60k && ! -e $out ]]; then  # the longer runs continue their 2x10^4-step run
    src=runs/sac/$name/seed0
    [[ -f $src/final.pt ]] || { echo "$tag continues the finished run $src: train that first" >&2; exit 2; }
    mkdir -p "$(dirname "$out")" && cp -r "$src" "$out" && rm -f "$out/final.pt" "$out/summary.json"
  fi
  if [[ ! -f $out/final.pt ]]; then
    resume=(); [[ -f $out/checkpoint.pt ]] && resume=(--resume)
    echo "[$(date +%T)] train $tag"
    multifinger train --config "$config" --seed 0 --steps "$steps" --no-progress --out "$out" "${resume[@]}"
  fi
  echo "[$(date +%T)] screen $tag"
  multifinger evaluate --policy sac --checkpoint "$out/final.pt" --repeats 1 --limit 40 \
      --out "runs/sac/eval/screen_${tag}_seed0" | tail -2
done
