# One GPU call: S2/S3 CMAC layout exploration (64 seeds per robot each), as concurrent
# processes sharing the card.
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.09
W=${W:-420}
mkdir -p /tmp/runs
run() { name=$1; shift; python train.py --out /tmp/runs/$name --max-wall-seconds $W --chunk-seconds 20 "$@" > /tmp/runs/$name.log 2>&1 & }
run s2_w25_5_a10 --preset s2_sf --robot spring_flamingo,m2 --tile-widths 0.25,0.05,1.0 --action-tile 10
run s2_w25_5_a6 --preset s2_sf --robot spring_flamingo,m2 --tile-widths 0.25,0.05,1.0 --action-tile 6
run s2_w20_4_a10_t32 --preset s2_sf --robot spring_flamingo,m2 --tile-widths 0.2,0.04,1.0 --action-tile 10 --tilings 32
run s2_w40_8_a10 --preset s2_sf --robot spring_flamingo,m2 --tile-widths 0.4,0.08,1.0 --action-tile 10
run s3_w25_5_a10 --preset s3_m2 --tile-widths 0.25,0.05,1.0 --action-tile 10
run s3_default --preset s3_m2
wait
for f in /tmp/runs/*.log; do echo "== $f"; grep -v -i warp $f | tail -5; done
