"""Aggregate a Monte-Carlo sweep: python scripts/aggregate.py sweep_dir=multirun/evaluate/<time>"""

import hydra

from rotorwind.tasks.common import output_dir, report_errors


@hydra.main(version_base=None, config_path="../conf", config_name="aggregate")
@report_errors
def main(cfg):
    from rotorwind.evaluation.aggregate import markdown, run

    agg = run(cfg, output_dir())
    print(markdown(agg, float(cfg.confidence)))


if __name__ == "__main__":
    main()
