# Session 6: the 1024-learner s1_swing_sweep (256 seeds per swing time) alone on the card, timed
# with start-up and compile (SPEC §6: < 5 min), with the options in $OPTS; then, if $BENCH is
# set, throughput at batch $BATCHES (default 1k, 4k, 16k).
R=/tmp/runs; rm -rf $R; mkdir -p $R  # scratch: a warm machine keeps the last call's runs
s=$(date +%s.%N)
python train.py --preset s1_swing_sweep --num-seeds 256 --out $R/s1_swing_sweep_1024 --chunk-seconds 10 \
  --max-wall-seconds ${W:-300} $OPTS > $R/s1_swing_sweep_1024.log 2>&1
echo "sweep process: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
grep -v -i warp $R/s1_swing_sweep_1024.log | grep -A6 "done in"
tar czf ${OUT:-/tmp}/runs_m.tgz --exclude=checkpoints -C $R .
if [ -n "$BENCH" ]; then
  timeout 250 python bench/throughput.py --batch ${BATCHES:-1024,4096,16384} --steps 500 --repeats 2 \
    --out ${OUT:-/tmp}/throughput_gpu.json > $R/bench.log 2>&1; grep -v -i warp $R/bench.log | tail -5
fi
