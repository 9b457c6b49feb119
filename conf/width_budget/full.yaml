# @package _global_
# Full training budget of the width sweep: exactly the shipped training (conf/train.yaml
# defaults: conf/data/paper.yaml, conf/optimizer/adam_lbfgs_lm.yaml); nothing is overridden.
# ~300 s per job at width 20 with 2 threads on the idle 2-core machine (docs/surrogates.md).
