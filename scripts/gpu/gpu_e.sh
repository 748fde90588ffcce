# One GPU call (session 3): the 1024-learner s1_swing_sweep (256 seeds per swing time, S1's
# default CMAC layout, the preset's then) alone on the card, uncapped and timed with compile;
# then kill -9 at a random point of a small S1 run, --resume, and compare its summary.json
# with an uninterrupted run's.
R=/tmp/runs; mkdir -p $R
/usr/bin/time -v python train.py --preset s1_swing_sweep --num-seeds 256 --out $R/s1_swing_sweep_1024 \
  --tile-widths 0.5,0.1,1.0 --action-tile 14 --tilings 16 --chunk-seconds 10 --max-wall-seconds ${W:-420} > $R/s1_swing_sweep_1024.log 2>&1
grep -v -i warp $R/s1_swing_sweep_1024.log | grep -v "^\s*\(Page\|Volun\|Invol\|Swap\|File\|Socket\|Signal\|Average\|Minor\|Major\|Exit\|Percent\|System\|User\)" | tail -14

small="--preset s1 --num-seeds 16 --max-trials 20 --chunk-seconds 5 --checkpoint-every 2"
python train.py $small --out $R/kr_full > $R/kr_full.log 2>&1
python train.py $small --out $R/kr_cut > $R/kr_cut.log 2>&1 & pid=$!
cut=$(python -c "import random; print(round(random.uniform(15, 35), 1))"); sleep $cut; kill -9 $pid; wait $pid
echo "killed after $cut s; checkpoints: $(ls $R/kr_cut/checkpoints | tr '\n' ' ')"
python train.py $small --out $R/kr_cut --resume > $R/kr_resume.log 2>&1
grep -v -i warp $R/kr_full.log | tail -3; grep -v -i warp $R/kr_resume.log | head -3; grep -v -i warp $R/kr_resume.log | tail -3
cmp $R/kr_full/summary.json $R/kr_cut/summary.json && echo "GPU resume: summary.json identical"
tar czf ${OUT:-/tmp}/runs_e.tgz --exclude=checkpoints -C $R .
