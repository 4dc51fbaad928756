"""Shipped motion clips (package data of wmimic)."""
