"""What a session, a plan or a fleet tells: the analyses over :mod:`exolog.dynamics`.

The model a session is analysed with (:mod:`.session`), re-simulation
(:mod:`.resim`), identification (:mod:`.identify`), energy (:mod:`.energy`: air,
motor, phases, tank, the session's sum, its text), autonomy and the time left
(:mod:`.autonomy`, :mod:`.remaining`), the pack read from a log (:mod:`.battery`),
heat, chatter and the device's ratings (:mod:`.heat`, :mod:`.chatter`,
:mod:`.ratings`), plans, sizing and optimisation (:mod:`.plan`, :mod:`.sizing`,
:mod:`.optimize`), and trends over sessions (:mod:`.trends`, the report's and the
fleet's). Imported by the API and above; see docs/ARCHITECTURE.md.
"""
