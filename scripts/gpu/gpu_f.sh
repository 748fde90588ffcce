# GPU kill/resume check: kill -9 a small S1 run at a random point after its first checkpoint,
# --resume it, and compare summary.json with an uninterrupted run's (same card, same versions).
R=/tmp/runs; mkdir -p $R
small="--preset s1 --num-seeds 16 --max-trials 20 --chunk-seconds 5 --checkpoint-every 2"
[ -f $R/kr_full/summary.json ] || python train.py $small --out $R/kr_full --overwrite > $R/kr_full.log 2>&1
rm -rf $R/kr_cut
python train.py $small --out $R/kr_cut > $R/kr_cut.log 2>&1 & pid=$!
cut=$(python -c "import random; print(round(random.uniform(40, 65), 1))"); sleep $cut; kill -9 $pid; wait $pid
echo "killed after $cut s; checkpoints: $(ls $R/kr_cut/checkpoints | tr '\n' ' ')"; grep -v -i warp $R/kr_cut.log | tail -2
python train.py $small --out $R/kr_cut --resume > $R/kr_resume.log 2>&1
grep -v -i warp $R/kr_full.log | tail -3; grep -v -i warp $R/kr_resume.log | head -3; grep -v -i warp $R/kr_resume.log | tail -3
cmp $R/kr_full/summary.json $R/kr_cut/summary.json && echo "GPU resume: summary.json identical"
tar czf ${OUT:-/tmp}/runs_f.tgz --exclude=checkpoints -C $R kr_full kr_cut kr_full.log kr_cut.log kr_resume.log
