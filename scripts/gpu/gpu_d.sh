# One GPU call (session 3): the 64-seed S2 presets at their then 100-trial limit, the
# robustness_grid preset uncapped, and S2 with a 300-trial limit (32 seeds per robot), as
# concurrent processes sharing the card. Results (no checkpoints) come back as one archive.
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.2
R=/tmp/runs; mkdir -p $R
run() { name=$1; shift; /usr/bin/time -v python train.py --out $R/$name --chunk-seconds 20 --max-wall-seconds ${W:-500} "$@" > $R/$name.log 2>&1 & }
run s2_sf --preset s2_sf --max-trials 100
run s2_m2 --preset s2_m2 --max-trials 100
run robustness_grid --preset robustness_grid
run s2_300 --preset s2_sf --robot spring_flamingo,m2 --num-seeds 32 --max-trials 300
wait
for f in $R/*.log; do echo "== $f"; grep -v -i warp $f | grep -v "^\s*\(Page\|Volun\|Invol\|Swap\|File\|Socket\|Signal\|Average\|Minor\|Major\|Exit\|Percent\|System\|User\)" | tail -12; done
tar czf ${OUT:-/tmp}/runs_d.tgz --exclude=checkpoints -C $R .
