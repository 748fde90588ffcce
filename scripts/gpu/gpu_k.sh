# One GPU call: every learning row under session 5's defaults (B_a 640 N s for both robots; S3's
# corrected reward timing and layout), all runs sharing the card, each capped at W s of wall.
R=/tmp/runs; mkdir -p $R
go() { n=$1; shift; python train.py "$@" --out $R/$n --chunk-seconds 10 --max-wall-seconds ${W:-450} > $R/$n.log 2>&1; }
s=$(date +%s.%N)
go s1_swing_sweep --preset s1_swing_sweep &
go s1 --preset s1 &
go s1_limp --preset s1_limp &
go s2_both --preset s2_sf --robot spring_flamingo,m2 &
go s3_m2 --preset s3_m2 &
go robustness_grid --preset robustness_grid &
wait
echo "all: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
for n in s1_swing_sweep s1 s1_limp s2_both s3_m2 robustness_grid; do echo "== $n"; grep -v -i warp $R/$n.log | grep -A6 "done in" | cut -c1-150; done
tar czf ${OUT:-/tmp}/rows_k.tgz --exclude=checkpoints -C $R .
