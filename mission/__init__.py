"""The pure layer: the paper's model as functions over numpy arrays (no I/O but file loading)."""

__all__: list[str] = []  # a namespace: import the modules themselves
