"""exolog: session logs of a hybrid elbow exoskeleton.

Stages, in the order data flows: :mod:`exolog.io` (logs → aligned series),
:mod:`exolog.dynamics.params` (the paper's plant), :mod:`exolog.dynamics.controllers` (controllers),
:mod:`exolog.dynamics.simulate` (closed and open loop), then the analyses built on them.
"""

__version__ = "0.1.0"
