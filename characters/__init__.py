"""Shipped MJCF characters (package data of wmimic)."""
