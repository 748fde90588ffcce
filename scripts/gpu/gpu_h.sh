# One GPU call: the 1024-learner s1_swing_sweep (256 seeds per swing time, the preset's fine CMAC
# layout) alone on the card, timed with start-up and compile; then the throughput benchmark
# after the learner's in-place CMAC update (session 3).
R=/tmp/runs; mkdir -p $R
s=$(date +%s.%N)
python train.py --preset s1_swing_sweep --num-seeds 256 --out $R/s1_swing_sweep_1024 \
  --chunk-seconds 10 --max-wall-seconds ${W:-330} > $R/s1_swing_sweep_1024.log 2>&1
echo "sweep process: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
grep -v -i warp $R/s1_swing_sweep_1024.log | tail -8
tar czf ${OUT:-/tmp}/sweep_h.tgz --exclude=checkpoints -C $R s1_swing_sweep_1024 s1_swing_sweep_1024.log
timeout 200 python bench/throughput.py --batch 1024,4096,16384 --steps 500 --repeats 2 \
  --out ${OUT:-/tmp}/throughput_gpu.json > $R/bench.log 2>&1; grep -v -i warp $R/bench.log | tail -4
