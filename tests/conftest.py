"""Suite-wide: a random registry port offset unless a test module sets its own, so a test never
talks to (or collides with) a bodycast system already running on this host's default ports."""
import os
import random

os.environ.setdefault("BODYCAST_PORT_OFFSET", str(random.Random(os.getpid()).randrange(31000, 33000, 10)))
