"""mjxbiped: batched bipedal walking (Chew & Pratt) with Virtual Model Control and CMAC Q-learning on MuJoCo MJX."""
