"""The click layer: parse options, call one stage, map errors to exit codes (in main.py)."""
