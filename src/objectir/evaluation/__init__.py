"""Evaluation harness: every method at every ratio, scored by the distortion error and perceptual measures.

``objectir eval DATA`` (and :func:`evaluate`) runs objectir's methods and the baselines of
:mod:`objectir.baselines` on a folder of images with object boxes, maps each annotated box into
each output exactly (objectir through the returned meshes with :func:`objectir.map_boxes`, the
baselines through their coordinate maps), and reports, per method and ratio:

- the distortion error ``E`` of the paper (Sec. 3.3; Tables 1-3): per image (the mean over each
  image's objects, then the mean over images, the paper's number) and per object;
- the objects lost (boxes that vanished; they count an error of 1, as the paper says);
- the object scale retention: mapped box area / (``s^2`` x input box area), with
  ``s = sqrt(h' w' / (h w))``, averaged over objects (1: kept its expected size; a method cannot
  hide a low ``E`` behind objects it shrank away);
- seconds per image (median and mean; the paper's Table 6), with ``torch.get_num_threads()``;
- failures (exceptions caught per image, counted, their messages kept in the JSON).

Published results of methods we cannot run (``baseline_boxes.json`` in the retarget-dev format)
enter the same tables, scored on the images they cover.

Convention:
    ``ratio`` is target width / source width (height kept); a height ratio keeps the width. Boxes
    are ``[x1, y1, x2, y2]`` pixels of the input (``x2``, ``y2`` exclusive). Methods are named by
    key: ``solver``, ``solver+det``, ``net``, ``net+det``, ``net+refine``, ``net+refine+det``
    (objectir; ``+det`` retargets with the default detector's boxes but scores the annotated ones),
    ``scale`` (SCL), ``crop`` (CR), ``sc`` (seam carving, optional).

The package's modules: :mod:`~objectir.evaluation.data` (datasets, published results),
:mod:`~objectir.evaluation.methods` (what runs), :mod:`~objectir.evaluation.measures` (scores of
one output), :mod:`~objectir.evaluation.runner` (:func:`evaluate`), :mod:`~objectir.evaluation.report`
(:class:`EvalReport`), :mod:`~objectir.evaluation.study` (the blind pairwise study kit,
``objectir study``) and :mod:`~objectir.evaluation.cli` (``objectir eval``).
"""

from __future__ import annotations

from .cli import register
from .data import Sample, load_dataset, load_published
from .methods import MethodOutput, available_methods, run_method
from .report import RESULT_FILES, SUMMARY_FIELDS, EvalReport
from .runner import DEFAULT_RATIOS, evaluate
from .study import make_study, score_study, split_study

__all__ = [
    "DEFAULT_RATIOS",
    "RESULT_FILES",
    "SUMMARY_FIELDS",
    "EvalReport",
    "MethodOutput",
    "Sample",
    "available_methods",
    "evaluate",
    "load_dataset",
    "load_published",
    "make_study",
    "register",
    "run_method",
    "score_study",
    "split_study",
]
