"""The source paper's published results (DESIGN.md section 3; paper Section IV, Tables II-IV),
for side-by-side comparison. ``(condition, arm, metric) -> (mean, sd)``; only what the text
gives (its Table I is an image we could not read)."""

from __future__ import annotations

PAPER_VALUES: dict[tuple[str, str, str], tuple[float, float]] = {
    ("sitting BMAT", "right", "sclera_force_mean_mN"): (31.49, 4.90),
    ("standing BMAT", "right", "sclera_force_mean_mN"): (40.57, 7.82),
    ("sitting BMAT", "left", "sclera_force_mean_mN"): (44.29, 5.27),
    ("sitting BMAC", "left", "sclera_force_mean_mN"): (52.25, 13.51),
    ("sitting BMAC", "right", "sclera_force_max_mN"): (167.94, 15.77),
    ("standing BMAC", "right", "sclera_force_max_mN"): (197.57, 21.93),
    ("sitting BMAT", "right", "sclera_force_max_mN"): (189.92, 18.71),
    ("standing BMAT", "right", "sclera_force_max_mN"): (290.49, 38.89),
    ("sitting BMAT", "left", "sclera_force_max_mN"): (165.76, 15.15),
    ("sitting BMAC", "left", "sclera_force_max_mN"): (184.09, 19.21),
    ("sitting BMAC", "right", "pct_time_sclera_over_120mN"): (0.26, 0.01),
    ("standing BMAC", "right", "pct_time_sclera_over_120mN"): (2.10, 0.46),
    ("sitting BMAT", "both", "completion_time_s"): (27.53, 6.47),
    ("sitting BMAC", "both", "completion_time_s"): (21.55, 17.47),
}

PAPER_PAIRS: tuple[tuple[str, str], ...] = (
    ("standing BMAC", "sitting BMAC"),
    ("standing BMAT", "sitting BMAT"),
    ("sitting BMAC", "sitting BMAT"),
)
"""The comparisons of the paper's Tables II-IV."""

PAPER_P_VALUES: dict[tuple[str, str, str, str], float] = {
    # (pair A, pair B, hand, metric) -> p; the paper prints 0 for p below its precision
    ("standing BMAC", "sitting BMAC", "right", "sclera_force_mean_mN"): 0.0,
    ("standing BMAC", "sitting BMAC", "right", "sclera_force_max_mN"): 1.3695e-11,
    ("standing BMAC", "sitting BMAC", "right", "completion_time_s"): 0.3854,
    ("standing BMAC", "sitting BMAC", "right", "pct_time_sclera_over_120mN"): 0.0,
    ("standing BMAC", "sitting BMAC", "left", "sclera_force_mean_mN"): 0.0179,
    ("standing BMAC", "sitting BMAC", "left", "sclera_force_max_mN"): 2.8404e-07,
    ("standing BMAC", "sitting BMAC", "left", "completion_time_s"): 0.3854,
    ("standing BMAC", "sitting BMAC", "left", "pct_time_sclera_over_120mN"): 0.0,
    ("standing BMAT", "sitting BMAT", "right", "sclera_force_mean_mN"): 7.6327e-10,
    ("standing BMAT", "sitting BMAT", "right", "sclera_force_max_mN"): 0.0,
    ("standing BMAT", "sitting BMAT", "right", "completion_time_s"): 5.2077e-04,
    ("standing BMAT", "sitting BMAT", "right", "pct_time_sclera_over_120mN"): 0.0,
    ("standing BMAT", "sitting BMAT", "left", "sclera_force_mean_mN"): 4.7921e-07,
    ("standing BMAT", "sitting BMAT", "left", "sclera_force_max_mN"): 0.0,
    ("standing BMAT", "sitting BMAT", "left", "completion_time_s"): 5.2077e-04,
    ("standing BMAT", "sitting BMAT", "left", "pct_time_sclera_over_120mN"): 0.0,
    ("sitting BMAC", "sitting BMAT", "right", "sclera_force_mean_mN"): 2.6583e-10,
    ("sitting BMAC", "sitting BMAT", "right", "sclera_force_max_mN"): 7.2431e-09,
    ("sitting BMAC", "sitting BMAT", "right", "completion_time_s"): 0.0267,
    ("sitting BMAC", "sitting BMAT", "right", "pct_time_sclera_over_120mN"): 0.0,
    ("sitting BMAC", "sitting BMAT", "left", "sclera_force_mean_mN"): 2.4950e-04,
    ("sitting BMAC", "sitting BMAT", "left", "sclera_force_max_mN"): 7.8348e-07,
    ("sitting BMAC", "sitting BMAT", "left", "completion_time_s"): 0.0267,
    ("sitting BMAC", "sitting BMAT", "left", "pct_time_sclera_over_120mN"): 0.0,
}
