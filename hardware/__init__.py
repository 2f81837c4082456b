"""Device interfaces (``hardware.interfaces``) and their Raspberry Pi backend (``hardware.pi``)."""

__all__: list[str] = []  # a namespace: import the modules themselves
