"""Policies wmimic trained itself and ships: ``walk.pt`` (the shipped walk clip, trained on a GPU; see the README)."""
