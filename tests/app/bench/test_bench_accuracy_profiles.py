"""The detection-accuracy profiles: what detection costs against the solver given the true rests."""

import numpy as np

from app.bench.accuracy_profiles import PROFILES, format_results, run_profile


def test_detection_costs_a_noisy_50_hz_part_little_against_the_true_rests():
    # 16 fixed sessions of the profile (8/8/12 mg, 3.9 mg steps, 1.5-3 s rests, two
    # knocks): before edge refinement the paired loss was 0.19 on these, after 0.05
    result = run_profile(PROFILES["noisy-50hz"], 16)
    assert np.all(np.isfinite(result.e2e_d2))
    assert np.mean(result.loss) < 0.10
    assert result.samples_kept > 0.97


def test_the_table_prints_both_rows_and_the_paired_loss():
    text = format_results([run_profile(PROFILES["quiet-100hz"], 2)])
    assert "solver on the true rests" in text and "end to end" in text and "paired loss" in text
