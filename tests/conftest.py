import os

# MAVLink 2 everywhere: pymavlink reads this at import time.
os.environ.setdefault("MAVLINK20", "1")
