"""Device interfaces (``hardware.interfaces``) and their Raspberry Pi backend (``hardware.pi``)."""
