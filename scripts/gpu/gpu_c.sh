# robustness_grid preset: S1 from scratch on mass 0.7-1.3 x length 0.85-1.15 (5 x 5), both robots, 16 seeds.
mkdir -p /tmp/runs
python train.py --preset robustness_grid --out /tmp/runs/robustness_grid --chunk-seconds 20 --max-wall-seconds ${W:-270} \
  > /tmp/runs/robustness_grid.log 2>&1
grep -v -i warp /tmp/runs/robustness_grid.log | tail -8
