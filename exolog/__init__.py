"""exolog: session logs of a hybrid elbow exoskeleton.

Stages, in the order data flows: :mod:`exolog.ingest` (MCAP log → aligned series),
:mod:`exolog.model` (the paper's plant), :mod:`exolog.control` (controllers),
:mod:`exolog.simulate` (closed and open loop), then the analyses built on them.
"""

__version__ = "0.1.0"
