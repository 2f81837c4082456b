"""The asyncio companion service: MAVLink link, control loops, mission executor, supervisor."""
