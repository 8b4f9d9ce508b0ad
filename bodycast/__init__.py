"""bodycast: scan a body once with an RGB-D camera, then stream only skeleton frames.

The shared floor every service stands on: registry, schemas, codec, bus, recording, taps,
geometry and the wire codecs used by both sender and receiver. Nothing here imports a service.
"""
__version__ = "0.1.0"
