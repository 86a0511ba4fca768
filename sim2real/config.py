"""``DiagnosisConfig``: every tunable number of the diagnosis, in one place.

Each field says what it sets and how its value was chosen. "Development seeds" are the
benchmark seeds tuning may look at (``results/sim2real/README.md`` lists which); the
headline numbers come from fresh seeds that no value here was chosen on. Values that are
physical or numerical conventions (filter orders, grids) say so.

``diagnose(ds, config=DiagnosisConfig(alpha=0.001))`` runs with other settings; the JSON
records the config it ran with (``config``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class DiagnosisConfig:
    """Settings of :func:`simgap.sim2real.diagnose.diagnose` (SI units)."""

    # --- the run: filtering and the train / validation / test split --------------------
    #: Low-pass (Hz) applied alike to residuals and regressors: differentiated encoder
    #: noise rises with frequency; the dynamics of an exciting run sit well below it.
    #: Convention (the robots' closed-loop bandwidths are 1.5-3 Hz).
    cutoff_hz: float = 15.0
    #: Block length, s, of the train / validation / train / test pattern; shorter (down to
    #: ``min_block_s``) when the run is too short for ``min_blocks`` blocks. Validation
    #: blocks choose the explanation, test blocks (never seen by the choice) report it.
    block_s: float = 1.0
    min_blocks: int = 20
    min_block_s: float = 0.3
    #: Shortest run the diagnosis accepts, s.
    min_seconds: float = 3.0
    #: Largest actuator delay searched, s (the vocabulary's dead times are below it).
    max_delay_s: float = 0.05
    #: Rows within this many cutoff periods of either end are left out of every fit and
    #: test: the zero-phase low-pass rings there. Convention.
    edge_periods: float = 3.0
    #: A ``qd`` that lags ``dq/dt`` by more than this many samples is a low-passed velocity
    #: and is replaced by backward differences of ``q``; half a sample is what a backward
    #: difference or a semi-implicit integrator lags.
    qd_lag_samples: float = 0.75
    #: Open-loop prediction horizon of the gap metric, s.
    horizon_s: float = 0.1
    #: A diverging replay's errors are clipped to this, rad or m.
    diverged: float = 10.0

    # --- held-out tests -----------------------------------------------------------------
    #: One-sided level of every held-out test (Student's t over blocks). Each candidate is
    #: tested once per channel; the level is divided by the number of candidates tested
    #: (Bonferroni), so a run's false-name probability stays near ``alpha``.
    alpha: float = 0.01
    #: Held-out blocks are cut into pieces of this length for the block tests, s (a piece
    #: holds two replay windows and several lengths of the low-pass' memory).
    test_piece_s: float = 0.25
    #: The nominal model's inertial parameters (every body's mass and rotational inertia)
    #: are taken as known to this relative standard deviation. A fitted parameter must
    #: stand out against what that error alone would fit (its prior-predictive spread)
    #: plus the noise, at ``alpha``. Set from how well a CAD model knows a robot's masses:
    #: 2.5 % is the standard deviation of an error anywhere within +-4 % (the benchmarks
    #: draw their plants' errors so).
    inertial_tolerance: float = 0.025
    #: ... and the instant within a sample at which the recorded velocity holds (a backward
    #: difference lags half a sample, a velocity filter more) to this many samples (1 s.d.).
    timing_tolerance_samples: float = 1.0
    #: ... and the instant within a sample at which a recorded command acts (a zero-order
    #: hold holds it over the whole sample; loggers stamp it at either end; accelerations
    #: from second differences of ``q`` straddle two samples) to this many samples (1 s.d.):
    #: a nuisance column (one clock for every joint), so a dead time, or any effect whose
    #: signature resembles commands acting late, must stand out against it. On a noise-free
    #: clean development run it took 98 % of the residual the exact model left (0.4 samples).
    command_timing_samples: float = 0.5
    #: ... within a physical range: a sampling convention shifts the commands by less than
    #: a sample (a hold, a stamp at either end, differences straddling two samples), so in
    #: a dead time's test that column's prior is a normal truncated at this many samples: a
    #: delay beyond it is the delay's, however little residual the fit leaves to weigh the
    #: prior by (elsewhere the column stays unbounded: it also absorbs the encoder noise a
    #: closed loop feeds back into its commands).
    command_timing_bound_samples: float = 1.0
    #: Relevance: a candidate is supported when it shrinks the validation replay gap
    #: significantly, or removes ``min_residual_drop`` of the validation residual's energy
    #: above the noise floor on its joints (or, for an encoder offset, of the kinematic
    #: residual's); whatever channel supports it, a named (first) effect must shrink the
    #: replay gap by ``min_shrink``: the diagnosis names what closes the gap, and a residual
    #: reduction that moves the prediction less is a closed-loop or sampling artefact more
    #: often than an effect (``results/sim2real/README.md`` has the development runs' count).
    min_shrink: float = 0.1
    min_residual_drop: float = 0.3
    #: ... and a second effect must shrink what the first leaves by at least this share
    #: (beside ``min_pair_gain`` on its replay channel).
    min_replay_gain: float = 0.02
    #: Score = validation gap ratio x (1 + penalty x fitted parameters): a tie-break that
    #: asks each extra parameter to buy 2 % of the gap.
    penalty: float = 0.02
    #: Candidates replayed after the residual-domain screening.
    shortlist: int = 6
    #: A second effect must cut the first's validation gap by this share (or pass the
    #: residual test on what the first leaves).
    min_pair_gain: float = 0.1

    # --- unexplained: the generic residual model ----------------------------------------
    #: The named vocabulary model must explain at least this share of what the generic
    #: (learned) residual model explains on validation data; otherwise the answer is
    #: ``unexplained``. 0.8: a vocabulary word must get most of the structure right.
    explained_share: float = 0.8
    #: ... and the generic model must shrink the validation gap by at least this share to
    #: claim that structure is there at all: it is flexible, and on clean development runs
    #: it finds closed-loop and sampling artefacts worth up to about 20 % of the gap.
    min_unexplained_gain: float = 0.3
    #: Position harmonics per joint (cycles per rad, or per 0.1 m on a slide) of the
    #: generic model, from 1 to this: reaches a 36-pole cogging ripple.
    generic_harmonics: int = 40
    #: Random velocity features (tanh of random combinations of the scaled joint speeds).
    generic_velocity_features: int = 48
    #: Spectral lines (time-periodic components) the generic model may pick per joint.
    generic_lines: int = 2
    #: Ridge strengths of the generic model tried (relative to its design's mean square),
    #: one chosen by 3-fold cross-validation over the training blocks. A grid spanning
    #: nearly unregularised to strongly shrunk.
    generic_ridge: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)

    # --- fits ---------------------------------------------------------------------------
    #: A parameter whose regressor is this small (normalised) or this ill-conditioned is
    #: not identifiable. Numerical conventions.
    min_signal: float = 1e-6
    max_cond: float = 1e6
    #: A parameter is flagged non-identifiable when its 95 % interval reaches further than
    #: this share of its value from it (the benchmarks score parameters within 20 %).
    max_rel_halfwidth: float = 0.2
    #: Friction: rows slower than ``friction_slow`` x the speed's std (or
    #: ``friction_noise`` x the velocity noise) are left out, ``friction_pad_s`` either
    #: side: there the dry force has not saturated (MuJoCo's soft friction, a Stribeck
    #: zone). A further low-pass at ``friction_cutoff_hz`` (the friction signal sits low).
    friction_slow: float = 0.2
    friction_noise: float = 3.0
    friction_pad_s: float = 0.08
    friction_cutoff_hz: float = 3.0
    #: An encoder offset beyond this share of the joint's range is implausible (on the
    #: dynamics; ``max_bias_fraction_ee`` when measured on ``ee``).
    max_bias_fraction: float = 0.05
    max_bias_fraction_ee: float = 0.25
    #: Every n-th training row enters the offset fit on ``ee``; a joint moves ``ee`` (its
    #: offset is fitted there) above ``ee_min_gain`` m per rad or m.
    ee_row_step: int = 4
    ee_min_gain: float = 1e-3
    #: A joint "rattles" (its encoder moves faster than any torque can move the nominal
    #: link: a motor in its gear play) when its high-frequency acceleration is
    #: ``rattle_rel`` times the median joint's and worth ``rattle_torque`` of its limit.
    rattle_rel: float = 5.0
    rattle_torque: float = 0.1
    #: Motor-side fits (seconds of simulation each) are tried at the joints whose
    #: validation residual left by the best residual-domain candidate exceeds this many
    #: noise floors once the generic model took what is a function of the state, and whose
    #: replay error that candidate leaves above ``motor_replay_left`` of the nominal
    #: model's there; at most ``motor_joints`` of them, loudest first.
    motor_excess: float = 5.0
    motor_replay_left: float = 0.1
    #: Fit a gear play beside the spring at every motor-side joint, not only where the
    #: encoder rattles (a loaded play rarely rattles). Off: on the development runs it
    #: named no play more and doubled the crane's CPU (``results/sim2real/README.md``).
    play_everywhere: bool = False
    motor_joints: int = 1
    #: Transmissions seen through ``ee`` (:mod:`simgap.sim2real.ee_side`): at most this many
    #: candidates; ``sign(u)`` smoothed over this share of the torque's s.d. (a convention,
    #: the play's switch sharper than the closed loop's torque changes); the stiffness (or
    #: width) grid about the regression's value and the damping ratios tried on the training
    #: rows (a geometric grid spanning the regression's typical error, a factor of two, and
    #: lightly to critically damped transmissions).
    ee_transmissions: int = 2
    ee_sign_width: float = 0.05
    ee_stiffness_factors: tuple[float, ...] = (0.5, 0.7, 1.0, 1.4, 2.0)
    elastic_zetas_ee: tuple[float, ...] = (0.03, 0.1, 0.3, 1.0)

    # --- motor-side fits (backlash, joint elasticity; simgap.sim2real.motor_side) --------
    #: Observer pull onto the measured motor state per sample (share of the difference).
    observer_gain: float = 0.3
    #: Open-loop pre-roll that picks a window's link start state, s.
    preroll_s: float = 0.05
    #: Off the grid a spring's observer runs only this long before each fit window, s.
    observer_lead_s: float = 0.2
    #: Training windows a motor-side fit replays (each costs a replay per evaluation).
    fit_windows: int = 32
    #: Backlash widths of the grid (rad, or m on a slide; geometric) and the rotor guess.
    width_grid: tuple[float, ...] = tuple(np.geomspace(5e-4, 0.1, 11))
    rotor_guess: float = 0.01
    #: Second rotor guess as a share of the joint's inertia (a geared motor's reflected
    #: inertia is a few % of a heavy joint's), tried when it is ``rotor_spread`` times
    #: away from the guess and the light solve leaves ``heavy_retry`` of the nominal error.
    rotor_fraction: float = 0.03
    rotor_spread: float = 3.0
    heavy_retry: float = 0.5
    #: Joint elasticity grid: link-side natural frequencies (Hz), damping ratios and rotors
    #: as shares of the link inertia.
    elastic_freqs: tuple[float, ...] = tuple(np.geomspace(2.0, 80.0, 9))
    elastic_zetas: tuple[float, ...] = (0.05,)
    elastic_rotor_fractions: tuple[float, ...] = (0.02, 0.15)
    #: Line search (log tolerance, iterations) and least-squares evaluations.
    line_xatol: float = 0.01
    line_iter: int = 10
    max_nfev: int = 6
    #: A spring's motor mode is held below this share of the encoder's Nyquist frequency:
    #: a mode the encoder cannot resolve fits sample-to-sample jitter, not a spring.
    motor_mode_nyquist: float = 0.8
    #: A play's width is flagged when half or twice the width replays the fit windows
    #: within this factor of the fit's mean squared error (a flat cost valley).
    width_profile: float = 1.7
    #: Largest contact penetration / spring deflection tried, in units of the joint's limit
    #: over the stiffness (elasticity) or rad / m (backlash).
    max_penetration: float = 0.05
    #: Share of the fit windows that no start mode predicts left out when choosing one.
    trim: float = 0.1
    #: Smallest Cauchy loss scale, rad or m (about an encoder's noise).
    scale_floor: float = 1e-5
    #: The motor-side fits skip the run's first seconds (a play or spring settling).
    settle_s: float = 0.5

    # --- the crane's flexible boom (seed 000's k-PCD models; simgap.sim2real.elastic) ----
    pcd_counts: tuple[int, ...] = (0, 1, 2)
    #: Share of the run the PCD parameters are fitted on (the rest: the tip gap), the rate
    #: it is decimated to (Hz), least-squares evaluations and the observer's bandwidth.
    pcd_fit_fraction: float = 0.4
    pcd_fit_rate: float = 100.0
    pcd_max_nfev: int = 15
    pcd_track: float = 20.0

    # --- the omni robot's wheels (simgap.sim2real.wheels) ------------------------------
    #: Replay horizon of the wheel diagnosis, s: a gripping wheel and a spinning one part by
    #: millimetres within it, and a free-spinning wheel's replay is not yet lost (tried
    #: 0.02-0.4 s on development runs; 0.02-0.1 s tell the slips apart alike).
    wheel_horizon_s: float = 0.1
    #: Slips tried (share of the tread's grip lost), denser where the remaining grip is
    #: small. Convention (a grid, not tuned on any run).
    #: Gain of the rollered replays' wheel-rate servo, N m s/rad: a free wheel's time
    #: constant ``J_w / kv`` is 3 ms, a gripping one's (the robot behind it) about 0.6 s.
    #: Tried 0 and 0.5 on development runs.
    wheel_servo_gain: float = 0.5
    #: Steps that a rollered replay's unmeasured trunk tilt settles for at each window's
    #: start (its contact mode, critically damped, settles in about 30 ms). Convention.
    wheel_settle_steps: int = 15
    wheel_slip_grid: tuple[float, ...] = (0.0, 0.4, 0.6, 0.75, 0.85, 0.9, 0.94)
    #: The refined slip's tolerance (a few % of the grip left at the grid's top). Convention.
    wheel_slip_xatol: float = 0.005

    def __post_init__(self) -> None:
        for name in ("alpha", "explained_share", "min_shrink", "min_residual_drop",
                     "min_unexplained_gain"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"DiagnosisConfig.{name} must be in (0, 1), got {v}")
        for name in ("cutoff_hz", "block_s", "horizon_s", "inertial_tolerance", "max_delay_s",
                     "wheel_horizon_s", "command_timing_bound_samples"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DiagnosisConfig.{name} must be > 0, got {getattr(self, name)}")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy (tuples as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
