# python scripts/claims.py claim=amax|refresh sweep_dir=multirun/<claim>/<time>
claim: ???                # amax | refresh
sweep_dir: ???
verbose: false
hydra:
  run:
    dir: ${sweep_dir}/summary
