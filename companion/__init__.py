"""The asyncio companion service: MAVLink link, control loops, mission executor, supervisor."""

__all__: list[str] = []  # a namespace: import the modules themselves
