"""Generation: bundles, the DiP and MDM rollouts, ``Generator`` and ``MotionBatch``, the prompt gate and the
``trustmotion.generate`` API. Networks live in ``models``; this package composes them with the schedule,
sampler and text encoder and owns no network code."""
