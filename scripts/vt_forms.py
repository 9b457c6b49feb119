"""Compare the VT co-state forms on the case-1 step: python scripts/vt_forms.py"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add sync cost

import hydra

from rotorwind.tasks.common import output_dir, report_errors, setup_torch


@hydra.main(version_base=None, config_path="pkg://rotorwind.conf", config_name="vt_forms")
@report_errors
def main(cfg):
    from rotorwind.experiments.vt_forms import compare_forms

    setup_torch()
    out = compare_forms(cfg, output_dir())
    for variant, forms in out["variants"].items():
        for form, r in forms.items():
            print(
                f"{variant:10s} {form:9s} overshoot {r['w_overshoot_mps']:.3f} m/s, settle "
                f"{r['w_settle_time_s']} s, max err {[round(e, 3) for e in r['max_abs_err_mps']]}"
            )


if __name__ == "__main__":
    main()
