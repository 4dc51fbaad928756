"""Policies wmimic trained itself and ships: ``walk.pt``, ``run.pt``, ``spinkick.pt`` and ``cartwheel.pt``
(DeepMimic's clips shipped in ``motions/``, trained on a GPU), ``punch_strike.pt`` (DeepMimic's punch with the strike
task, trained on a GPU) and ``walk_heading.pt`` (the procedural walk with the heading task, trained on the CPU); the
README says how each was trained and what it reaches."""
