# Session 6: screen CMAC layouts for the swing sweep's T_s 0.5 on 256 seeds each, with the
# trial limit at 90 so that "reached" is SPEC §4's "within 90 trials". One run at a time (a
# batch of 256 leaves the card latency-bound; runs side by side would only time-slice).
# Usage: RUNS="name|opts;name|opts" bash scripts/gpu/gpu_l.sh
R=/tmp/runs; mkdir -p $R
IFS=';' read -ra items <<< "$RUNS"
for it in "${items[@]}"; do
  name=${it%%|*}; opts=${it#*|}
  s=$(date +%s.%N)
  python train.py --preset s1_swing_sweep --swing-time 0.5 --num-seeds 256 --max-trials 90 --chunk-seconds 10 \
    --max-wall-seconds ${W:-240} --out $R/$name $opts > $R/$name.log 2>&1
  echo "$name ($opts): $(python -c "print(round($(date +%s.%N) - $s, 1))") s"
  grep -v -i warp $R/$name.log | grep -A3 "done in" | tail -2
done
tar czf ${OUT:-/tmp}/runs_l.tgz --exclude=checkpoints --exclude='*.png' -C $R .
