"""What the benchmarks share and no ``bodycast bench NAME`` command of its own: argument types
(:mod:`.options`), the printed result (:mod:`.output`), the machine a figure was measured on
(:mod:`.machine`), free ports (:mod:`.ports`), child processes (:mod:`.processes`), the stand-in
ends they spawn (:mod:`.probe`), the emulated bad link (:mod:`.netem`), the test persons
(:mod:`.persons`) and .NET binary framing (:mod:`.nrbf`).

A module here never imports a command (``benchmarks.<name>``); commands import these.
"""
