"""Identify the joint's physical parameters from session logs.

Two methods, after Gautier and Janot:

IDIM-LS (inverse dynamic model, least squares)
    The joint model (``docs/model.md``) is linear in its parameters,
    ``J acc + b omega + f_c sgn(omega) = k1 X1 - k2 X2 + k_m u3 + tau_g``,
    so one linear least-squares solve fits them. Signals: the measured angle through a
    zero-phase 4th-order Butterworth low-pass (``sosfiltfilt``) whose cut-off follows
    the motion (:func:`idim_cutoff_Hz`: 3–10 Hz on 10 ms logs, higher by
    ``(10 ms / ts)^(1/5)`` on faster ones, at most 0.4 of the sampling rate),
    so 8th order in effect and no phase lag), differentiated by central differences
    (``omega``) and the second difference (``acc``). *Every* column is built from the
    raw samples first and then passed through the same filter ("parallel filtering"):
    the equation holds sample by sample, filtering both sides with one linear filter
    keeps it exact, and a muscle's torque, which jumps where the gate switches, is
    smoothed exactly as ``acc`` is. The motor command is held over a tick (zero-order
    hold), so the second difference of the angle sees the mean of the commands of the
    two ticks around a sample (exact for piecewise-constant torque); the regressor is
    that mean. The speed's sign (Coulomb friction) is a ``tanh`` 0.01 rad/s wide, or a
    hundredth of the motion's RMS speed if narrower (a linear axis in m/s). The gates ``s(theta - theta0)`` switch on the measured angle, at the
    crossing of ``theta0`` timed to a fraction of a tick (:func:`_gate_schedule`),
    weighted by the share of each sample's triangular window past it.
DIDIM / output error by multiple shooting
    The session is re-simulated through the model in segments of
    :data:`SEGMENT_S` (0.4 s), each started from the measured state, all segments in
    one compiled pass (:func:`.sensitivity.segments_tangent_kernel`, with no
    derivative directions; cost linear in log length). The
    valves follow the recorded commands through the first-order lag ``tau_p`` (solved
    exactly within each tick, simulated over the whole log), so the fit uses the
    recorded motion *and* the measured pressures: ``tau_p`` is fitted from commanded
    against measured pressure. The motion is integrated with RK4 (one step a tick:
    two gave the same estimates to four digits at twice the cost);
    the gates switch where the measured angle crossed ``theta0``, the step split there
    (continuous in the parameters: a gradient solver does not stall). Each segment's
    start angle and speed are nuisance parameters, projected out in closed form
    (variable projection on their simulated sensitivities), because a speed
    differentiated from an encoder is off by about 0.01 rad/s and would otherwise
    dominate the residual. Long logs: at most 3000 segments (20 min), spread evenly,
    enter the fit. Solved by
    ``scipy.optimize.least_squares`` (trust-region reflective, bounds) from the IDIM
    estimate, with the Jacobian of forward sensitivities (the simulation differentiated
    by hand, every column in one pass, :mod:`.sensitivity`), segments split among threads.

    This is the closed-loop *data* fitted open loop over short horizons, not a
    re-simulation through the controller: the recorded commands are what the
    controller output, and reproducing the device's observer and nominal model over
    0.4 s would add nothing but their mismatch.

Several logs share the physical parameters (``b, f_c, k1, k2, k_m, tau_p``). Inertia
and gravity moment depend on the load: the estimated ``inertia_kgm2`` and
``gravity_moment_Nm`` are those of the *first* log, and log ``i`` uses
``J_i = J + (Mp_i Lm_i^2 + m_i l_i^2) - (Mp_1 Lm_1^2 + m_1 l_1^2)`` (and the same for
``(Mp Lm + m l) g``): the forearm's ``I_cm`` is what is shared, so this is the model's
``J = I_cm + m l^2 + Mp Lm^2`` with ``I_cm`` common. Per-log values are reported.

Scale: the equation fixes the parameters only up to a common factor, so one
must be known; by default ``motor_gain = 1`` and the gravity moment from the session's
load and geometry. Each fixed value is then tested against the data (IDIM with it
freed): a fixed value the data contradict is a warning.

Uncertainty: residuals of filtered 100 Hz data, and of segments started from filtered
states, are correlated, so ``sigma^2 (X'X)^-1`` understates the error. Both methods
use a delete-one-block jackknife (linearised; blocks of 0.8 s of rows or of two
segments), :func:`_jackknife_cov`. A Newey-West sandwich was tried first and gave
standard deviations 1.5–2 times too small on 15 s logs. ``tests/test_identify.py``
checks coverage on 24 simulated logs. The standard deviations cover noise, not model
error: on long logs (an hour) a small model mismatch dominates (see the whiteness
check, which then fails).

``--method both`` reports, for the motion parameters, the method with the smaller
relative standard deviations (:func:`_pick`; ``tau_p`` always from DIDIM), and both
methods' estimates under ``estimates``.

Fit % is measured on the last ``validate`` fraction of each log, not used for
the fit; the residual whiteness check is a Ljung-Box test on the validation residuals
(IDIM: the equation residual every 0.1 s; DIDIM: each segment's end error, with the
segment's start angle and speed projected out as in the fit, since the error of a
start speed differentiated from the encoder is shared by consecutive segments and
would fail the test on a model that matches the plant).

Stages, one module each: :mod:`.data` (preparation, actuators present), :mod:`.idim`,
:mod:`.didim`, :mod:`.valve` (lag and dead time), :mod:`.checks` (uncertainty,
whiteness, widening, choices), :mod:`.core` (the pipeline), :mod:`.output` (table and
parameters file).

Muscle force models: ``linear`` (``F = k p``) and ``mckibben``
(``F = k p ((1 - eps)^2 - beta)/(1 - beta)``, ``eps = eps0 + c x`` with ``x`` the
travel that shortens the muscle). ``--muscle-model auto`` fits both by IDIM, reports
both (parameters, held-out fit, whiteness, BIC) and keeps McKibben only when its BIC
is lower by 10 and its held-out fit is not worse; DIDIM then refines the chosen one.
``eps0`` is held (see :data:`.names.SHAPE_FREE_DEFAULT` for why).

Uncertainty that admits model error: where the chosen method's validation residuals
are not white, or IDIM and DIDIM disagree by more than two combined stds, the
reported std is widened by :func:`.checks.widen_std` and the result says so.
"""

from .core import choose_model, identify_logs
from .data import idim_cutoff_Hz
from .names import PARAM_NAMES, UNITS
from .output import format_identification, write_params
from .results import IdentificationResult, MethodResult, ParameterEstimate
from .valve import ValveEstimate, estimate_valve

__all__ = ["PARAM_NAMES", "UNITS", "IdentificationResult", "MethodResult",
           "ParameterEstimate", "ValveEstimate", "choose_model", "estimate_valve",
           "format_identification", "identify_logs", "idim_cutoff_Hz", "write_params"]
