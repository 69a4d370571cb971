"""The real pump rig (../shared/data/real-eha/): study.py (runs, folds, twins, the studies), sensors.py (the signal checks' section), ``python -m pipelines.real_bench`` writes reports/real-bench/."""
