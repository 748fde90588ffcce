# Session 9: T_s 0.5 screens (scripts/gpu/gpu_l.sh, $RUNS) and then S2 on both robots with the
# options in $S2OPTS, 64 seeds each, capped at $W2 s of wall.
RUNS="$RUNS" W=${W:-200} bash scripts/gpu/gpu_l.sh
R=/tmp/runs2; rm -rf $R; mkdir -p $R
if [ -n "$S2OPTS" ]; then
  s=$(date +%s.%N)
  python train.py --preset s2_sf --robot spring_flamingo,m2 --num-seeds 64 --chunk-seconds 10 \
    --max-wall-seconds ${W2:-250} --out $R/s2 $S2OPTS > $R/s2.log 2>&1
  echo "s2 ($S2OPTS): $(python -c "print(round($(date +%s.%N) - $s, 1))") s"
  grep -v -i warp $R/s2.log | grep -A3 "done in" | tail -3
  tar czf ${OUT:-/tmp}/runs_s2.tgz --exclude=checkpoints --exclude='*.png' -C $R .
fi
