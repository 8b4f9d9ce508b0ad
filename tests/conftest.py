"""Suite-wide: a random registry port offset unless a test module sets its own, so a test never
talks to (or collides with) a bodycast system already running on this host's default ports."""
import os
import random

# below the ephemeral range (32768+), above the helpers' fixed offsets in most modules
os.environ.setdefault("BODYCAST_PORT_OFFSET", str(random.Random(os.getpid()).randrange(20000, 26000, 10)))
