"""What a session, a plan or a fleet tells: the analyses over :mod:`exolog.dynamics`.

Re-simulation (:mod:`.resim`), identification (:mod:`.identify`), energy
(:mod:`.energy`), autonomy and the time left (:mod:`.autonomy`, :mod:`.remaining`),
the pack read from a log (:mod:`.battery`), heat and chatter (:mod:`.heat`,
:mod:`.chatter`), plans, sizing and optimisation (:mod:`.plan`, :mod:`.sizing`,
:mod:`.optimize`), and trends over sessions (:mod:`.trends`). Imported by the API
and above; see docs/ARCHITECTURE.md.
"""
