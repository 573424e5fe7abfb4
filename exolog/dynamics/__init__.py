"""The device's physics: the plant, the controllers, the device's stores, the simulator.

The layer above the log readers (:mod:`exolog.io`) and below the analyses
(:mod:`exolog.analysis`); see docs/ARCHITECTURE.md. Model parameters
(:mod:`.params`, :mod:`.physics`), the plant (:mod:`.plant`), controllers and the
law's prices (:mod:`.controllers`, :mod:`.law`), references (:mod:`.reference`), the
closed and open loops (:mod:`.simulate`), the device settings (:mod:`.device`), the
muscles' air (:mod:`.air`), the pack's circuit (:mod:`.battery`) and the simulator of
whole sessions (:mod:`.scenarios`).
"""
