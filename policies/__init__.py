"""Policies wmimic trained itself and ships: ``walk.pt``, ``run.pt`` and ``spinkick.pt`` (DeepMimic's clips shipped
in ``motions/``, trained on a GPU) and ``walk_heading.pt`` (the procedural walk with the heading task, trained on the
CPU); the README says how each was trained and what it reaches."""
