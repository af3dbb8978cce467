# The zoo's shared SAC options and its train() function; sourced by bench/train_zoo.sh and
# bench/train_primitives.sh after they set $out (the output directory) and $py (the python).
#
# Every task: SAC 300-200-100, indicator reward, discount 0.95, terminal bonus 10, no step or trap
# penalty; shaping (hop and distance weights 5), counterfactual automaton states, one hindsight
# copy; evaluation on 100 seeded episodes every 5,000 steps, the best evaluated checkpoint kept.
common=(--chunk 5000 --eval-episodes 100 --target 0.95 --no-curriculum --random-automaton-reset
  --terminal-bonus 10 --shaping --shaping-hop-weight 5 --shaping-distance-weight 5
  --counterfactual --hindsight 1
  --learning-rate 1e-3 --tau 0.05 --replay-keep 10000 --seed 0 --save-skills "$out")
train() {  # task budget [more train_plates.py options, which win over the shared ones]
  "$py" bench/train_plates.py --tasks "$1" --budget "$2" "${common[@]}" "${@:3}" \
    --json "$out/$1.json" >"$out/$1.log" 2>&1
}
