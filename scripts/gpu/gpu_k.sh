# One GPU call under session 5's defaults (B_a 640 N s): the 1024-learner s1_swing_sweep (256
# seeds per swing time) alone on the card, timed with start-up and compile (SPEC §6: < 5 min);
# then the robustness grid (800 learners), each capped at W s of wall.
R=/tmp/runs; mkdir -p $R
s=$(date +%s.%N)
python train.py --preset s1_swing_sweep --num-seeds 256 --out $R/s1_swing_sweep_1024 --chunk-seconds 10 \
  --max-wall-seconds ${W:-300} > $R/s1_swing_sweep_1024.log 2>&1
echo "sweep process: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
grep -v -i warp $R/s1_swing_sweep_1024.log | grep -A6 "done in"
python train.py --preset robustness_grid --out $R/robustness_grid --chunk-seconds 10 \
  --max-wall-seconds ${W:-300} > $R/robustness_grid.log 2>&1
grep -v -i warp $R/robustness_grid.log | grep "done in"
tar czf ${OUT:-/tmp}/runs_k.tgz --exclude=checkpoints -C $R .
timeout 150 python bench/throughput.py --batch 1024,4096 --steps 500 --repeats 2 \
  --out ${OUT:-/tmp}/throughput_gpu.json > $R/bench.log 2>&1; grep -v -i warp $R/bench.log | tail -4
