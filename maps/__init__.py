"""Shipped joint maps for ``wmimic retarget`` (package data of wmimic; the format is in wmimic/jointmap.py)."""
