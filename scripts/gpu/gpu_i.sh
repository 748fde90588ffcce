# One GPU call: the stance-ankle gain B_a (eq. 4) against swing time, to pick one gain for all
# rows: s1_swing_sweep (fine CMAC layout, initial speed 0) x B_a {20, 160, 640, 2560} x 64 seeds =
# 1024 learners in one batch, timed with start-up and compile; then the throughput benchmark.
R=/tmp/runs; mkdir -p $R
s=$(date +%s.%N)
python train.py --preset s1_swing_sweep --ankle-gain 20,160,640,2560 --num-seeds 64 \
  --out $R/s1_swing_ankle_gain --chunk-seconds 10 --max-wall-seconds ${W:-420} \
  > $R/s1_swing_ankle_gain.log 2>&1
echo "sweep process: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
grep -v -i warp $R/s1_swing_ankle_gain.log | tail -8
tar czf ${OUT:-/tmp}/ankle_gain_i.tgz --exclude=checkpoints -C $R s1_swing_ankle_gain s1_swing_ankle_gain.log
timeout ${B:-100} python bench/throughput.py --batch 1024,4096 --steps 500 --repeats 2 \
  --out ${OUT:-/tmp}/throughput_gpu.json > $R/bench.log 2>&1; grep -v -i warp $R/bench.log | tail -4
