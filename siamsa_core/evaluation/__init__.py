"""OPE evaluation: metrics (release and MATLAB modes), result folders, reports, peers.

Pure numpy: ``evaluate_video(gt_xywh, pred_xywh, mode)`` scores one video and
``evaluate_results(dataset, results_dir, mode)`` a result folder. Plots live in
:mod:`siamsa_core.evaluation.report` (matplotlib, imported only there).
"""

from siamsa_core.evaluation.benchmark import (evaluate_results, evaluate_trackers,  # noqa: F401
                                              find_trackers, scale_variation_profile)
from siamsa_core.evaluation.metrics import (MODES, evaluate_video, overlap_ratio,  # noqa: F401
                                            summarize_videos)

__all__ = ['MODES', 'evaluate_results', 'evaluate_trackers', 'evaluate_video', 'find_trackers',
           'overlap_ratio', 'scale_variation_profile', 'summarize_videos']
