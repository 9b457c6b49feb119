# python scripts/aggregate.py sweep_dir=multirun/evaluate/<time>
sweep_dir: ???            # folder holding the sweep's */results.json
confidence: 0.95          # two-sided interval of the mean (Student t over seeds)
verbose: false

hydra:
  run:
    dir: ${sweep_dir}/aggregate
