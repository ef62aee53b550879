"""Shipped scenario files (package data); load them with ``cosearch.load_scenario(name)``."""
