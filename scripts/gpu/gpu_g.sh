# One GPU call: whether XLA_FLAGS=--xla_gpu_deterministic_ops=true makes GPU runs repeat bit
# for bit, kill -9 / --resume included, and what the flag costs in wall time against default
# flags.
R=/tmp/runs; mkdir -p $R

small="--preset s1 --num-seeds 16 --max-trials 20 --chunk-seconds 5 --checkpoint-every 2"
t() {  # t NAME: one uninterrupted small run into $R/NAME, and its process wall time
  local s=$(date +%s.%N); python train.py $small --out $R/$1 > $R/$1.log 2>&1
  echo "$1: $(python -c "print(round($(date +%s.%N) - $s, 1))") s wall"; }
export XLA_FLAGS=--xla_gpu_deterministic_ops=true
t det1; t det2
cmp $R/det1/summary.json $R/det2/summary.json && echo "deterministic ops: two runs identical"
python train.py $small --out $R/det_cut > $R/det_cut.log 2>&1 & pid=$!
cut=$(python -c "import random; print(round(random.uniform(35, 55), 1))"); sleep $cut; kill -9 $pid; wait $pid
echo "killed after $cut s; checkpoints: $(ls $R/det_cut/checkpoints | tr '\n' ' ')"
python train.py $small --out $R/det_cut --resume > $R/det_resume.log 2>&1
grep -v -i warp $R/det_resume.log | head -3
cmp $R/det1/summary.json $R/det_cut/summary.json && echo "deterministic ops: resumed run identical"
unset XLA_FLAGS
t default1; t default2
cmp $R/default1/summary.json $R/default2/summary.json && echo "default flags: two runs identical"
for n in det1 default1; do echo "$n: $(grep -v -i warp $R/$n.log | grep steps/s | tail -1)"; done
tar czf ${OUT:-/tmp}/runs_g.tgz --exclude=checkpoints -C $R .
