# Session 7: does recording the scan's while loop (and its conditionals) as a CUDA graph cut
# the per-step latency that bounds the 1024-learner sweep? Throughput of raw and learn at
# batch 1024 with XLA's defaults and with WHILE/CONDITIONAL command buffers; if the second is
# at least 10 % faster on learn, the whole 1024 sweep with it (timed with start-up). Its first
# half ran on an H200 (bench/results/command_buffers_h200.json): 5 % slower, so no sweep.
R=/tmp/runs; rm -rf $R; mkdir -p $R
CB="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
python bench/throughput.py --batch 1024 --kinds raw,learn --steps 500 --repeats 3 --out $OUT/tp_default.json \
  2>&1 | grep -v -i warp | tail -1
XLA_FLAGS="$CB" python bench/throughput.py --batch 1024 --kinds raw,learn --steps 500 --repeats 3 \
  --out $OUT/tp_cmdbuf.json 2>&1 | grep -v -i warp | tail -3
gain=$(python -c "import json; a, b = (json.load(open('$OUT/tp_' + k + '.json'))['results'][0]['learn']['steps_per_s'] for k in ('default', 'cmdbuf')); print(round(b / a, 3))" 2>/dev/null)
echo "learn cmdbuf/default: $gain"
if python -c "import sys; sys.exit(0 if float('${gain:-0}') >= 1.1 else 1)"; then
  s=$(date +%s.%N)
  XLA_FLAGS="$CB" python train.py --preset s1_swing_sweep --num-seeds 256 --out $R/s1_swing_sweep_1024_cmdbuf \
    --chunk-seconds 10 --max-wall-seconds ${W:-300} > $R/s1_swing_sweep_1024_cmdbuf.log 2>&1
  echo "sweep process: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
  grep -v -i warp $R/s1_swing_sweep_1024_cmdbuf.log | grep -A6 "done in"
  tar czf $OUT/runs_n.tgz --exclude=checkpoints -C $R .
fi
