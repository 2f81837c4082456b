"""The pure layer: the paper's model as functions over numpy arrays (no I/O but file loading)."""
