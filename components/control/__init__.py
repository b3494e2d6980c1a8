"""Estimation and control.

- ``estimator``: ``AlgebraicEstimator``, the algebraic estimators of F (``estimator_math``);
- ``controllers``: ``ModelFreeController`` (iP/iPD), ``PIDController``, ``FlatnessController``;
  their laws in ``controllers_math``;
- ``tuning``: offline design of the PID baselines (linear bicycle, pole placement, stability);
  no per-step law needs it.
"""
