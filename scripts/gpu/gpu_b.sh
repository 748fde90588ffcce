# The 1024-learner s1_swing_sweep (256 seeds per swing time), alone on the card, timed with compile.
mkdir -p /tmp/runs
/usr/bin/time -v python train.py --preset s1_swing_sweep --num-seeds 256 --out /tmp/runs/s1_swing_sweep_1024 \
  --chunk-seconds 10 --max-wall-seconds ${W:-450} > /tmp/runs/s1_swing_sweep_1024.log 2>&1
grep -v -i warp /tmp/runs/s1_swing_sweep_1024.log | tail -14
