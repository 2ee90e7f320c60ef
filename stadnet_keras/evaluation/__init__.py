"""Evaluation of a trained run: ``stadnet evaluate``.

- :mod:`.evaluate` — :func:`~stadnet_keras.evaluation.evaluate.evaluate_run` on a run directory;
- :mod:`.tables` — ``results.md`` laid out like the paper's Table 1 and Table 2;
- :mod:`.timing` — prediction time per video, with device labels.

The ``stadnet evaluate`` command is :mod:`stadnet_keras.commands.evaluate`.

The metrics (:mod:`stadnet_keras.metrics`) and figures (:mod:`stadnet_keras.figures`)
are leaf modules, so training (the static detector's confusion matrix) uses them too.
"""
