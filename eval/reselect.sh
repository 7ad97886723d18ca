#!/usr/bin/env bash
# Choose a finished sweep trial's model again over more validation episodes, in a copy of its
# run folder (the trial's own files are not touched), and evaluate the new choice on the
# sweep's test episodes (in results/sweep, 500 from seed 1000) when it differs from the sweep's.
#
#   bash eval/reselect.sh SWEEP_DIR SCENARIO CONFIG SEED EPISODES OUT_DIR
#   bash eval/reselect.sh results/sweep 4 baseline 4 100 /tmp/reselect
#
# Prints one line: scenario, config, seed, the sweep's episode and test success, the new
# episode and its test success.  Writes OUT_DIR/sSCENARIO/CONFIG/seedSEED/ (the copy, with
# its validation.csv) and, when evaluated, its eval.json.
set -euo pipefail
if [ $# -ne 6 ]; then
  echo "usage: bash eval/reselect.sh SWEEP_DIR SCENARIO CONFIG SEED EPISODES OUT_DIR" >&2
  exit 2
fi
sweep=$1 scenario=$2 config=$3 seed=$4 episodes=$5 out=$6
uavfire=${UAVFIRE:-uavfire}
run="$sweep/runs/s$scenario/$config/seed$seed"
record="$sweep/evals/s$scenario/$config/seed$seed.json"
for path in "$run/config.yaml" "$run/models" "$record"; do
  [ -e "$path" ] || { echo "reselect: $path is missing (is this a finished trial of a sweep?)" >&2; exit 2; }
done
models=("$run"/models/ep-*.zip)
if [ ! -e "${models[0]}" ]; then
  echo "reselect: no model files (models/ep-N.zip) in $run; they are not kept in git, so rerun the trial on this checkout" >&2
  exit 2
fi
copy="$out/s$scenario/$config/seed$seed"
mkdir -p "$copy/models"
cp "$run/config.yaml" "$copy/"
cp "${models[@]}" "$copy/models/"
$uavfire select "$copy" --episodes "$episodes" >&2
# the sweep's choice, its test success and its test episodes
read -r old_episode old_success test_episodes test_seed < <(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(r['sweep']['selected_episode'], r['success_rate'], r['episodes'], r['seed'])" "$record")
new=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['episode'])" "$copy/models/best.json")
if [ "$new" = "$old_episode" ]; then
  new_success=$old_success  # the same model: the sweep's evaluation is its test result
else
  $uavfire eval --scenario "$scenario" --checkpoint "$copy/models/best.zip" --episodes "$test_episodes" --seed "$test_seed" \
    --json "$copy/eval.json" >&2
  new_success=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['success_rate'])" "$copy/eval.json")
fi
echo "s$scenario $config seed$seed sweep: ep$old_episode $old_success reselected over $episodes: ep$new $new_success"
