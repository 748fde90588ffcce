# One GPU call: the stance-ankle gain B_a against every learning row, 64 seeds each, all four
# runs sharing the card (B_a 20 rows exist: results/learning/*_cpu). Then S3 under the corrected
# myopic reward timing with the fine CMAC layout at alpha 0.5.
R=/tmp/runs; mkdir -p $R
go() { n=$1; shift; python train.py "$@" --out $R/$n --chunk-seconds 10 --max-wall-seconds ${W:-450} > $R/$n.log 2>&1; }
s=$(date +%s.%N)
go sweep_ag --preset s1_swing_sweep --ankle-gain 160,640,2560 --num-seeds 64 &
go s1_ag --preset s1 --ankle-gain 160,640,2560 &
go s2_ag --preset s2_sf --robot spring_flamingo,m2 --ankle-gain 640 --num-seeds 64 &
go s3_ag --preset s3_m2 --tilings 32 --tile-widths 0.25,0.05,1.0 --action-tile 6 --alpha 0.5 --ankle-gain 20,160,640,2560 &
wait
echo "all: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"
for n in sweep_ag s1_ag s2_ag s3_ag; do echo "== $n"; grep -v -i warp $R/$n.log | grep -A12 "done in"; done
tar czf ${OUT:-/tmp}/ankle_gain_j.tgz --exclude=checkpoints -C $R .
