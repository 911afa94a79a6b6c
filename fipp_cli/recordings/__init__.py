"""Recording readers: one per container format, behind one registry (``registry.py``)."""
