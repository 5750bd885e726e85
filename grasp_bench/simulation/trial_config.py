"""How the grasp trial executes a grasp: its settings (GraspTrialConfig, one frozen dataclass)
and the slow reference trial the fast defaults were measured against; docs/PHYSICS_TRIAL.md
keeps the measurements behind each setting."""

from __future__ import annotations

from dataclasses import dataclass

from grasp_bench.config import require

__all__ = ["REFERENCE_TRIAL", "GraspTrialConfig"]


@dataclass(frozen=True)
class GraspTrialConfig:
    """How a grasp is executed in pybullet (see grasp_trial). Lengths in m, times in s,
    speeds in m/s, masses in kg.

    The defaults are the fast trial; ``REFERENCE_TRIAL`` is the slow one each saving was
    measured against (docs/PHYSICS_TRIAL.md#why-the-measurements).
    """

    #: Bullet multiplies the two bodies' coefficients, so 1.0 leaves each contact the
    #: object's own friction (docs/PHYSICS_TRIAL.md#friction).
    pad_friction: float = 1.0
    approach_speed: float = 0.25
    close_speed: float = 0.15
    #: The longest the fingers close; the close ends sooner once they are still
    #: (settle_time).
    close_time: float = 0.8
    #: The lift: lift_height in lift_time, speeding up and slowing down at lift_acceleration
    #: (m/s^2, raised to 4 h / t^2 when lift_time is too short for it) and cruising between;
    #: how long the load lasts loosens a marginal grip, not only its peak
    #: (docs/PHYSICS_TRIAL.md#the-lift-measured-again-on-400-grasps).
    lift_height: float = 0.20
    lift_time: float = 0.6
    lift_acceleration: float = 2.0
    #: The hold, shaken: a circle of shake_radius at shake_hz and a twist of shake_twist
    #: (rad) about the vertical, faded in over shake_ramp and out over the last shake_ramp;
    #: a fixed fade, so a shorter hold is no harsher (docs/PHYSICS_TRIAL.md#the-hold).
    hold_time: float = 0.3
    shake_radius: float = 0.01
    shake_hz: float = 2.0
    shake_twist: float = 0.15
    shake_ramp: float = 0.125
    #: How far a gripper box may dip below the table top before the grasp counts as
    #: unreachable (the labeller allows none; this forgives float rounding of stored poses).
    table_tolerance: float = 0.001
    #: Extra opening beyond the grasp's width at the pre-grasp, capped at the stroke.
    open_margin: float = 0.01
    palm_mass: float = 0.5
    #: Each finger's mass: heavier than a pad's 0.05, as the solver converges better with
    #: masses nearer the objects' (docs/PHYSICS_TRIAL.md#masses-and-motors).
    finger_mass: float = 0.2
    #: Success: lifted at least this much and touching both fingers at the end.
    min_lift: float = 0.10
    #: Simulation step, and solver iterations per step in the close (solver_iterations) and
    #: in the lift and hold (lift_iterations): the coarsest that keep thin objects' outcomes
    #: (docs/PHYSICS_TRIAL.md#time-step-and-solver-iterations).
    time_step: float = 0.003
    #: The step of the lift and the hold, when not time_step (None: time_step): measured as
    #: one of the trial's speed-ups (docs/measurements/2026-12-25-speed.md), not a default.
    lift_time_step: float | None = None
    solver_iterations: int = 50
    lift_iterations: int = 50
    #: The solver stops iterating once the largest change of an impulse in an iteration is
    #: below this: pybullet's default 1e-7 runs every iteration almost always
    #: (docs/PHYSICS_TRIAL.md#why-the-measurements).
    solver_residual: float = 1e-5
    #: Bullet's friction cone (pybullet's default) or, when False, a pyramid of two
    #: independent directions, which held fewer (docs/PHYSICS_TRIAL.md#why-the-measurements).
    cone_friction: bool = True
    #: Start the simulation where the open gripper's swept volume along the approach first
    #: comes within approach_clearance of the object, rather than at the pre-grasp: the
    #: free part of the approach is checked geometrically (exactly: the boxes move along
    #: their own x axis, so their swept volumes are boxes).
    skip_free_approach: bool = True
    approach_clearance: float = 0.005
    #: When the whole approach is free, start the close the same way: the fingers already
    #: as far closed as their swept volumes prove free, less approach_clearance.
    skip_free_close: bool = True
    #: The close ends once the fingers have moved slower than settle_speed for settle_time:
    #: on the object, at a stop, or both; nothing changes after that.
    settle_time: float = 0.015
    settle_speed: float = 0.005
    #: Stop as soon as the outcome is decided: fingers closed all the way on fewer than two
    #: contacts after the close, or an object touching neither finger for lost_time during
    #: the lift and hold (it is falling).
    early_stop: bool = True
    #: With early_stop, end the hold where its fade-out begins: the shake only eases after
    #: that, and no outcome changed (docs/PHYSICS_TRIAL.md#the-hold).
    skip_fade_out: bool = True
    lost_time: float = 0.05
    #: With early_stop, decide a success in the lift and stop there (the rest of the lift
    #: and the hold skipped): once past decide_from of the lift, the object risen min_lift +
    #: decide_margin, touching both fingers, and moved under decide_speed (m/s) and turned
    #: under decide_turn (rad/s) against the palm over the last decide_window (s). A held
    #: object creeps steadily against the palm, so a rate decides, not a distance. Off by
    #: default: 1.25-1.36x faster, but it held 2 more of thesis 1.5.0's 2,038 simulated rows
    #: (the hold would have shaken them loose), so it waits for a new dataset version
    #: (docs/PHYSICS_TRIAL.md#the-decision-in-the-lift).
    decide_in_lift: bool = False
    decide_from: float = 0.5
    #: Negative, the lift decides below min_lift (not below 1 cm): sooner, and the measure
    #: still counts the lift to go (docs/measurements/2026-12-25-speed.md).
    decide_margin: float = 0.005
    decide_window: float = 0.05
    decide_speed: float = 0.02
    decide_turn: float = 0.1
    #: Fingertip grasps: a grasp approaching downwards whose lowest box corner (at the grasp
    #: pose and width) is at most tip_snap above the table is moved on along its approach
    #: until that corner is tip_depth below the table top, as a guarded move would leave
    #: it; below, not level, so a fork's edge cannot wedge under a pad
    #: (docs/PHYSICS_TRIAL.md#step-by-step, step 2).
    tip_snap: float = 0.0015
    tip_depth: float = 0.0005
    #: How far a closing finger may sink below the table top (the arm's and fingers'
    #: compliance) before it stops on the table.
    table_sink: float = 0.001

    def __post_init__(self) -> None:
        require(self.lift_time_step is None or self.lift_time_step > 0,
                "lift_time_step must be > 0, or None for time_step")
        require(self.time_step > 0 and min(self.solver_iterations, self.lift_iterations) >= 1
                and self.solver_residual >= 0,
                "time_step must be > 0, solver_iterations and lift_iterations >= 1, "
                "solver_residual >= 0")
        require(min(self.approach_speed, self.close_speed, self.close_time, self.lift_time,
                    self.lift_acceleration) > 0,
                "approach_speed, close_speed, close_time, lift_time and lift_acceleration "
                "must be > 0")
        require(0 <= self.decide_from <= 1 and min(self.decide_window, self.decide_speed,
                                                   self.decide_turn) > 0,
                "decide_from must be in [0, 1], decide_window, decide_speed and decide_turn "
                "> 0")
        require(min(self.hold_time, self.settle_time, self.lost_time, self.open_margin,
                    self.approach_clearance, self.table_tolerance, self.tip_snap,
                    self.tip_depth, self.table_sink, self.shake_ramp) >= 0,
                "times, margins and tolerances must be >= 0")
        require(self.min_lift + self.decide_margin >= 0.01,
                "decide_margin must leave min_lift + decide_margin >= 0.01 m")


#: The slow trial the fast defaults were measured against: the whole approach simulated
#: from the pre-grasp, the full 0.8 s close, a 1 s lift and a 1 s hold, no early stop, at
#: 1 ms steps with 200 solver iterations (about 1 s of CPU a trial).
REFERENCE_TRIAL = GraspTrialConfig(lift_time=1.0, lift_acceleration=4.0, hold_time=1.0,
                                   time_step=0.001,
                                   solver_iterations=200, lift_iterations=200,
                                   solver_residual=1e-7, skip_free_approach=False,
                                   settle_time=0.8, early_stop=False)
