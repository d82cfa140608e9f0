"""Calibration against the real SHER logs and the paper (issue 15).

    ../shared/data (real logs)  --reallog-->  Traces  --stats.trial_stats-->  per-trial figures
    SingleHandOperator on the surgical plant, safety off  --sim.run_trials-->  Traces  --^
    compare.compare(real, sim) -> rows with the issue's bars, PASS/FAIL; figure.calibration_figure

``sherlearn calibrate`` prints both tables (this one and sim vs the paper's) and writes them.
"""

from sherlearn.calibration.stats import STAT_NAMES, Summary, Trace, summarize, trial_stats

__all__ = ["STAT_NAMES", "Summary", "Trace", "summarize", "trial_stats"]
