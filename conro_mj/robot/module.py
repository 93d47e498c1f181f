"""The Conro module's numbers and geometry, in one place.

Every physical number of the testbed lives here, with its source or marked ASSUMPTION.
Module frame: origin at the module's geometric centre, +x from the passive end (port 3)
towards the active connector (port 1), +z out of the back ("belly-down" means -z faces
the floor), +y completes a right-handed frame. Lengths in metres, masses in kg, angles in
radians unless a name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_TYPE", "PortRef", "ACTIVE_CENTER_X", "ACTIVE_MASS", "ACTIVE_PORT", "ACTIVE_SIZE",
    "APPROACH_AMPLITUDE_SCALE", "APPROACH_STRIDE_M", "APPROACH_LINE_DEG", "APPROACH_SEARCH_M",
    "APPROACH_LOOK_EVERY_M", "APPROACH_LOOK_DEG", "APPROACH_LOOK_POINTS", "APPROACH_HEAR",
    "APPROACH_FALLING", "APPROACH_LOOK_AHEAD_M", "APPROACH_SPAN_M", "APPROACH_GRID_M",
    "APPROACH_STOP_M", "APPROACH_MAX_CYCLES", "APPROACH_STEER_GAIN", "APPROACH_MAX_BIAS_DEG",
    "APPROACH_READY_M", "APPROACH_READY_SIDE_M", "APPROACH_READY_TURN_DEG", "APPROACH_LEAD",
    "APPROACH_LEAD_FROM_M", "APPROACH_BACK_OFFS", "APPROACH_BACK_CYCLES",
    "APPROACH_LOST_SCANS", "APPROACH_TIMEOUT_S", "BODY_CENTER_X", "BODY_MASS", "BODY_SIZE",
    "BODY_X", "CONTACT_SOLIMP", "CONTACT_SOLREF", "CURL_SECONDS", "CURL_STANDOFF_DEG",
    "DOCK_AIM_HOLD_S", "DOCK_AIM_ROUNDS", "DOCK_AIM_STANDOFFS_M", "DOCK_DWELL_S",
    "DOCK_MIN_STEP_DEG", "DOCK_SCAN_POINTS", "DOCK_SCAN_STEP_DEG", "DOCK_STEP_DEG",
    "DOCK_TIMEOUT_S", "DOCK_WIGGLE_DEG", "DROP_HEIGHT", "E2E_RETRIES", "FLOOR_FRICTION",
    "FLOOR_FRICTION_MAX", "FRAME_OVERHEAD_BYTES", "GRAVITY", "HALF_LENGTH", "HOP_LATENCY",
    "ID_BYTES", "IR_ACCEPT_HALF_ANGLE_DEG", "IR_BEAM_HALF_ANGLE_DEG", "IR_BITS_PER_BYTE",
    "IR_BIT_RATE", "IR_CONTACT_LATERAL", "IR_OFFSET", "IR_RANGE", "IR_RECESS",
    "IR_SENSE_FLOOR", "IR_SENSE_HALF_ANGLE_DEG", "IR_SENSE_RANGE", "IR_STRENGTH_EXPONENT",
    "IR_STRENGTH_NEAR", "IR_UPDATE_PERIOD", "JOINTS", "JOINT_ARMATURE", "JOINT_DAMPING",
    "JOINT_GAP", "JOINT_LIMIT_SOLIMP", "JOINT_LIMIT_SOLREF", "JOINT_RANGE_DEG",
    "LARGE_ROBOT_MODULES", "LARGE_TIMESTEP", "LATCH_ANGLE_TOL_DEG", "LATCH_CENTRE_TOL",
    "LATCH_PULL_IN_S", "LENGTH", "LOOP_WELD_SOLIMP", "LOOP_WELD_SOLREF", "MASS",
    "MAX_FLOOR_PENETRATION_MM", "MAX_JOINT_OVERSHOOT_DEG", "MAX_MODULE_ID",
    "MAX_MODULE_PENETRATION_MM", "MAX_RETRIES", "MAX_WELD_ANGLE_DEG", "MAX_WELD_GAP_MM",
    "MERGE_ARM_MODULES", "MERGE_BEND_DEG", "MERGE_CORRECTIONS", "MERGE_FIRST_SCAN",
    "MERGE_HOLD_S", "MERGE_KEEP_READINGS", "MERGE_LOOK_AHEAD_M", "MERGE_PRESS_M",
    "MERGE_RAMP_S", "MERGE_REACH_HOLD_S", "MERGE_RETRACT_M", "MERGE_RETRACT_S", "MERGE_STAGES",
    "MERGE_TIMEOUT_S", "MERGE_WIGGLE", "MESSAGE_TIMEOUT", "MODULE_FRICTION",
    "PASSIVE_CENTER_X", "PASSIVE_MASS", "PASSIVE_PORTS", "PASSIVE_SIZE", "PITCH_AXIS",
    "PITCH_RANGE_DEG", "PITCH_X", "PORTS", "PORTS_PER_BYTE", "PORT_GEOMETRY",
    "ROLLING_FRICTION", "SEGMENTS", "SERVO_COMMAND_PERIOD", "SERVO_KP", "SERVO_SPEED",
    "SERVO_TORQUE", "SILENT_MASK_BYTES", "STAND_CORNER_DEG", "STAND_ENDS_S", "STAND_LIFT_S",
    "TIMESTEP", "TORSIONAL_FRICTION", "WATCH_FREE_EVERY", "WATCH_FREE_RETRIES",
    "WATCH_HEARD_SLACK", "WATCH_MISSED_RETRIES", "WATCH_PERIOD", "WATCH_PHASE_STEP",
    "WATCH_RETRIES", "WATCH_TIMEOUT", "YAW_AXIS", "YAW_RANGE_DEG", "YAW_X", "Port",
    "face_frame", "floor_friction", "ir_sites", "joint_range",
]

# --- Overall size and mass -------------------------------------------------------------
LENGTH = 0.108  # m, passive end face to active face. Source: the paper, Sec. 2.
MASS = 0.115  # kg. Source: the paper, Sec. 2.
HALF_LENGTH = LENGTH / 2
# The type tag of the paper's Sec. 3 (what tells heterogeneous modules apart); every module
# of this testbed is a Conro module unless an assembly says otherwise.
DEFAULT_TYPE = "conro"

# --- Segments ---------------------------------------------------------------------------
# Passive connector: a 1 in delrin cube. Source: ISI Conro page "Second CONRO prototype".
PASSIVE_SIZE = (0.0254, 0.0254, 0.0254)
PASSIVE_CENTER_X = -HALF_LENGTH + PASSIVE_SIZE[0] / 2
# Active connector (latch + pin holes): ASSUMPTION, 26 mm long, the cube's cross-section.
ACTIVE_SIZE = (0.0256, 0.0254, 0.0254)
ACTIVE_CENTER_X = HALF_LENGTH - ACTIVE_SIZE[0] / 2

# Segment masses: ASSUMPTION split of the paper's 115 g (delrin cube of 16.4 cm^3 at
# 1.41 g/cm^3 is 23 g solid, lightened by its pin and IR pockets; two micro servos of
# about 20 g plus battery and board in the body; latch mechanism in the active connector).
PASSIVE_MASS = 0.020
BODY_MASS = 0.070
ACTIVE_MASS = 0.025
assert abs(PASSIVE_MASS + BODY_MASS + ACTIVE_MASS - MASS) < 1e-12

SEGMENTS = ("passive", "body", "active")

# --- Joints and the body ------------------------------------------------------------------
# Yaw between passive connector and body, pitch between body and active connector.
# Source for the order, and for the shape: ISI Conro page "Second CONRO prototype
# (HARDWARE)": a tail on the passive cube reaches to the yaw servo and an arm on the pitch
# servo holds the active connector, which is what lets the segments swing past each other.
# ASSUMPTION, the model of that: each joint axis lies JOINT_GAP inside its connector's inner
# face, and the body's block (its servos, battery and board) starts JOINT_GAP beyond where
# the connector's corners can reach over +-90 degrees (its half-width from the axis). The
# tail and the arm live in that space and are not modelled. So no segment of a module meets
# another over the whole joint range (tests/robot/test_module_shape.py sweeps it).
YAW_AXIS = (0.0, 0.0, 1.0)
PITCH_AXIS = (0.0, 1.0, 0.0)
JOINT_GAP = 0.001  # m
YAW_X = -HALF_LENGTH + PASSIVE_SIZE[0] + JOINT_GAP
PITCH_X = HALF_LENGTH - ACTIVE_SIZE[0] - JOINT_GAP
# Joint ranges: ASSUMPTION, the +-90 deg travel of a 180 deg hobby servo.
YAW_RANGE_DEG = (-90.0, 90.0)
PITCH_RANGE_DEG = (-90.0, 90.0)
# Body block: ASSUMPTION, 30 mm wide, 25.4 mm high, between the reaches of the connectors
# (the passive cube turns about z, so its reach is its half-width in y; the active connector
# turns about y, so its half-height in z): 27.6 mm long.
BODY_X = (YAW_X + PASSIVE_SIZE[1] / 2 + JOINT_GAP, PITCH_X - ACTIVE_SIZE[2] / 2 - JOINT_GAP)
BODY_SIZE = (BODY_X[1] - BODY_X[0], 0.030, 0.0254)
BODY_CENTER_X = (BODY_X[0] + BODY_X[1]) / 2
JOINTS = ("yaw", "pitch")
JOINT_RANGE_DEG = {"yaw": YAW_RANGE_DEG, "pitch": PITCH_RANGE_DEG}

# --- Servo (position actuator) ----------------------------------------------------------
# ASSUMPTION: a micro hobby servo, e.g. TowerPro MG90S datasheet: 2.2 kg*cm stall torque
# at 4.8 V (0.216 N*m), 0.1 s/60 deg no-load speed (10.5 rad/s). Conro's own servo model
# is not published.
SERVO_TORQUE = 0.22  # N*m, actuator force limit
SERVO_SPEED = math.radians(60.0) / 0.10  # rad/s, target slew-rate limit
# Servo command rate: hobby servos take a new position in every 20 ms PWM frame (50 Hz);
# source: the standard RC servo signal (1-2 ms pulse, 20 ms frame). The gait controller
# updates its targets at this rate; the slew limit still applies every physics step.
SERVO_COMMAND_PERIOD = 0.02  # s
# ASSUMPTION: proportional gain saturating the torque at about 8 deg of error, a gearbox
# reflected inertia (armature) and viscous damping typical of geared micro servos.
SERVO_KP = 1.6  # N*m/rad
JOINT_ARMATURE = 2.0e-5  # kg*m^2
JOINT_DAMPING = 0.02  # N*m*s/rad

# --- Inertial sensor (closed-loop control, control/steering.py) ---------------------------
# ASSUMPTION: Conro's modules had no inertial sensor (the paper's sense IR only). Each module
# is given a 6-axis MEMS part in its body segment, modelled on the InvenSense MPU-6050
# (product specification PS-MPU-6000A-00 rev. 3.4): gyro rate noise 0.005 deg/s/sqrt(Hz),
# accelerometer noise 400 ug/sqrt(Hz), its digital low-pass set to about 20 Hz (DLPF_CFG 4).
# The firmware reads it once per servo command. Its zero-rate offset (datasheet: +-20 deg/s)
# is removed by an at-rest calibration at power-up; what is left per axis is drawn from
# GYRO_BIAS_SD (ASSUMPTION, of the order of a consumer gyro's bias instability, 5-10 deg/h).
IMU_PERIOD = SERVO_COMMAND_PERIOD  # s
IMU_BANDWIDTH_HZ = 20.0
GYRO_NOISE_DENSITY = math.radians(0.005)  # rad/s/sqrt(Hz)
GYRO_BIAS_SD = math.radians(0.01)  # rad/s per axis, after the at-rest calibration
ACCEL_NOISE_DENSITY = 400e-6 * 9.80665  # m/s^2/sqrt(Hz): 400 ug, g the standard gravity
# The rates' noise is that of the 20 Hz bandwidth; the rate itself is sampled, not filtered.
# The part's own 6-axis fusion (its motion processor) gives the attitude: yaw relative to an
# arbitrary zero, drifting as the z bias and rate noise integrate (physics/imu.py); its tilt
# is taken as exact (ASSUMPTION: the fusion holds tilt to a fraction of a degree).
# A module's sensor report to the host (two joint angles, three rates, three forces and the
# attitude quaternion, 2 bytes each; the host differences the angles for their rates): what
# the host hears is as old as the reports of all driven modules take over the host cable at
# IR_BIT_RATE (sense/observe.py; ASSUMPTION: the cable runs the IR protocol).
SENSOR_REPORT_BYTES = 24

# --- Contact ----------------------------------------------------------------------------
# Floor friction (sliding), a scene parameter (build_model(friction=...), --friction).
# Source: Shackelford, "Materials Science and Engineering Handbook" (CRC, 2001), Table 399:
# polyacetal (Delrin) homopolymer, static friction 0.1-0.3 against steel. 0.3, the top of
# that range, is chosen for a hard floor under the plastic modules; that a floor behaves
# like steel is an ASSUMPTION. The floor geom has contact priority 1, so MuJoCo uses the
# floor's coefficients (not the max of the two geoms') for every module-floor contact.
FLOOR_FRICTION = 0.3
# The largest floor friction a scene takes: rubber on concrete is about 1 (the test floor
# here is 1.0); at 2.0 the catalog robots stay within the physical-validity thresholds
# (deepest floor contact 0.48-0.64 mm over 10 s: quadruped, hexapod, snake8), at 3 the
# quadruped's reaches 1.07 mm and at 1000 it sinks 182 m. Measured, 2026-12-24.
FLOOR_FRICTION_MAX = 2.0
# Torsional and rolling coefficients of every contact. ASSUMPTION (no published value).
TORSIONAL_FRICTION = 0.005
ROLLING_FRICTION = 0.0001
# Module-module contacts (self-collision of the plastic bodies): the max of the two geoms'
# coefficients, i.e. this value. ASSUMPTION, kept from the first module model (before the
# floor became a parameter); it matters only where two modules rub.
MODULE_FRICTION = (0.8, TORSIONAL_FRICTION, ROLLING_FRICTION)


def floor_friction(sliding: float | None = None) -> tuple[float, float, float]:
    """The floor geom's (sliding, torsional, rolling) friction; None: FLOOR_FRICTION."""
    s = FLOOR_FRICTION if sliding is None else sliding
    return (s, TORSIONAL_FRICTION, ROLLING_FRICTION)

# Contact softness of every contact (floor and module-module), MuJoCo's solref (time
# constant s, damping ratio) and solimp (dmin, dmax, width m, midpoint, power). ASSUMPTION
# (numerics): hard plastic on a hard floor sinks micrometres; a soft constraint sinks about
# its impact speed times its time constant, and MuJoCo keeps the time constant at least two
# steps. Two steps of TIMESTEP, critically damped, is the stiffest stable choice: measured
# over 10 s catalog walks (scripts/bench_gait_quality.py), the deepest floor contact falls
# from 7.1-9.6 mm (MuJoCo's default 0.02 s on 2 ms steps) to 0.4-0.6 mm; at 1 ms steps
# (0.002 s) it was 0.9-1.2 mm, over the 1 mm threshold. solimp: MuJoCo's default.
CONTACT_SOLREF = (0.001, 1.0)
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
# The joints' end stops (soft limit constraints, solreflimit/solimplimit) and the welds of
# latched docks: the same two-step time constant, and an impedance of 0.99-0.999 (MuJoCo's
# default 0.9-0.95 lets a constraint that the servos push against give 10 times more). With
# MuJoCo's defaults loop6 went 8.5 degrees past its range and its weld opened 3.6 mm / 2.4
# degrees; with these 0.13 degrees and 0.08 mm / 0.10 degrees (10 s walks). ASSUMPTION.
JOINT_LIMIT_SOLREF = (0.001, 1.0)
JOINT_LIMIT_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
LOOP_WELD_SOLREF = (0.001, 1.0)
LOOP_WELD_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)

# --- Simulation -------------------------------------------------------------------------
# ASSUMPTION (numerics, not hardware): 0.5 ms steps with the implicit-in-velocity
# integrator, so that contacts, end stops and welds can be stiff (their time constants are
# two steps, see above). What it costs: four times the steps of the former 2 ms.
TIMESTEP = 0.0005
# ASSUMPTION (numerics): long loop-free robots step at 5 ms (4 physics steps per 20 ms
# servo command). Why: at 100 modules the constraint solver is ~80% of mj_step (Newton's
# Hessian J'DJ over the contact rows, whose Jacobians span the whole body chain) and the
# cost per step barely depends on the step size. The trade: MuJoCo raises every time
# constant to two steps (10 ms), so such a robot sinks millimetres into the floor and its
# runs report physical: false (docs/physics.md, "Physical validity"). Not used for robots with a
# loop-closing weld.
LARGE_TIMESTEP = 0.005
LARGE_ROBOT_MODULES = 20  # a loop-free robot with at least this many modules uses it
GRAVITY = (0.0, 0.0, -9.81)
DROP_HEIGHT = 0.003  # m, gap between the lowest point and the floor at the start.

# --- Physical validity (physics/validity.py) ---------------------------------------------
# Thresholds of a physical run. ASSUMPTION, a choice: penetration below 1 mm is under 4% of
# the 25.4 mm connector cube and of the order of a hard plastic's surface compliance under a
# module's weight; a servo horn's backlash is about 1 degree, so a joint past its end stop
# by more is not the hardware; a latched connector is pinned, so a weld open by more than
# 0.5 mm or 0.5 degrees is a soft constraint showing, not a latch.
MAX_FLOOR_PENETRATION_MM = 1.0
MAX_MODULE_PENETRATION_MM = 1.0
MAX_JOINT_OVERSHOOT_DEG = 1.0
MAX_WELD_GAP_MM = 0.5
MAX_WELD_ANGLE_DEG = 0.5

# --- Ports ------------------------------------------------------------------------------
# Numbering from the paper's Fig. 9 (README, "Assembly files"): 1 = active connector
# face, 2 and 4 = passive side faces (+y and -y), 3 = passive end face.
PORTS = (1, 2, 3, 4)
ACTIVE_PORT = 1
PASSIVE_PORTS = (2, 3, 4)
PortRef = tuple[int, int]  # (module id, port number): one end of a dock or of an IR link


@dataclass(frozen=True)
class Port:
    """A docking face: its segment, centre and outward normal in the module frame."""

    number: int
    segment: str
    center: tuple[float, float, float]
    normal: tuple[float, float, float]


_PC = PASSIVE_CENTER_X
_PH = PASSIVE_SIZE[0] / 2
PORT_GEOMETRY = {
    1: Port(1, "active", (HALF_LENGTH, 0.0, 0.0), (1.0, 0.0, 0.0)),
    2: Port(2, "passive", (_PC, _PH, 0.0), (0.0, 1.0, 0.0)),
    3: Port(3, "passive", (-HALF_LENGTH, 0.0, 0.0), (-1.0, 0.0, 0.0)),
    4: Port(4, "passive", (_PC, -_PH, 0.0), (0.0, -1.0, 0.0)),
}

# --- Infrared pairs ---------------------------------------------------------------------
# Each face carries an emitter and a receiver side by side, IR_OFFSET either side of the
# face centre along lateral = up x normal. Two faces that meet with both modules the same
# way up put each emitter on the other's receiver; with one module belly-up the emitters
# meet (the paper, Sec. 4).
IR_OFFSET = 0.006  # m. ASSUMPTION: 12 mm between emitter and receiver on a 25.4 mm face.
IR_RANGE = 0.020  # m. ASSUMPTION: short-range serial link, reliable to 2 cm.
# ASSUMPTION: faces pressed together (no gap along the normal) link whatever the beam angle
# while the photodiode lies within this of the LED's axis: a 3 mm LED lens on the other
# face. Without it a docked pair slid 1 mm sideways (a soft weld under load) lost its link.
IR_CONTACT_LATERAL = 0.003  # m
IR_BEAM_HALF_ANGLE_DEG = 30.0  # ASSUMPTION: emitter half-power half-angle.
IR_ACCEPT_HALF_ANGLE_DEG = 30.0  # ASSUMPTION: receiver field of view, half-angle.
IR_UPDATE_PERIOD = 0.2  # s between IR link recomputations during a run (5 Hz). ASSUMPTION.
# Received strength (IRSensor.strengths), an analog reading of the receiver, for docking:
#   s = cos^k(theta_e) * cos^k(theta_r) / (1 + (r / r0)^2), 1 at contact and aligned,
# where r is emitter-receiver distance and theta_e / theta_r the angles of the line between
# them off the emitter's and the receiver's axes (the face normals). ASSUMPTION, a
# Lambertian-like LED (cos^k) on a cosine-weighted photodiode with inverse-square spreading.
# k: the same 30 deg half-power half-angle as IR_BEAM_HALF_ANGLE_DEG, cos^k(30 deg) = 0.5.
IR_STRENGTH_EXPONENT = math.log(0.5) / math.log(math.cos(math.radians(30.0)))  # 4.82
# r0: below a few mm the photodiode saturates instead of growing as 1/r^2. ASSUMPTION, of
# the order of the 5 mm LED package.
IR_STRENGTH_NEAR = 0.005  # m
# Where the angles are measured from: the LED and the photodiode recessed this far behind
# their faces (0: on the face, the plain model). Measured with scripts/bench_docking.py
# (then with the opposed-pair probes on, no wiggle) at 4 mm: smoother near contact (a face
# touching while offset or turned still reads some), sloppy 6-curls docked 8/10, but exact
# 6-curls 8/10 and 8-curls 4/10, against 10/10 and 8/10 at 0 (6/10 sloppy); so 0.
# ASSUMPTION (the pocket depth is not published).
IR_RECESS = 0.0  # m
# Sensing (not talking) floor and range: ASSUMPTION, a 10-bit ADC on the photodiode resolves
# 1/1024 of full scale; a lower reading is noise and is reported as 0. Aligned, s falls to
# that floor at r = r0 * sqrt(1023) = 16 cm, the sensing range. Larger than the 2 cm link
# range because a level needs no decoded 9600 baud bits, only a reading above the noise.
# The cones cut off at 60 deg, where cos^k is 1/28 of the on-axis value.
IR_SENSE_FLOOR = 1.0 / 1024
IR_SENSE_RANGE = IR_STRENGTH_NEAR * math.sqrt(1.0 / IR_SENSE_FLOOR - 1.0)  # m, 0.16
IR_SENSE_HALF_ANGLE_DEG = 60.0
# --- Docking: latch tolerance and the IR-guided approach (conro_mj/control/docking.py) ----
# Latch tolerance. ASSUMPTION: Conro's latch pins enter chamfered holes that pull a face in
# from a few mm and degrees off (the suggested values): face centres within 3 mm,
# face frames within 5 deg (the full relative rotation, so tilt and roll count), and the
# IR pair of the two faces linked (which also refuses a face turned over).
LATCH_CENTRE_TOL = 0.003  # m
LATCH_ANGLE_TOL_DEG = 5.0
# A latch closing pulls its faces together from within that tolerance: the validity report
# holds its weld to MAX_WELD_GAP_MM / MAX_WELD_ANGLE_DEG from when they first meet, or from
# LATCH_PULL_IN_S after it closed at the latest. ASSUMPTION (the pins' travel is not
# documented; the merge scenario's weld met well within it, measured).
LATCH_PULL_IN_S = 0.5
# Approach controller (pattern search on the log of the strengths). ASSUMPTION, tuned in
# simulation: a probe steps one joint target by DOCK_STEP_DEG (halved down to
# DOCK_MIN_STEP_DEG when a whole sweep finds nothing better), holds it DOCK_DWELL_S (the
# servo slews 4 deg in 7 ms; the rest lets the chain settle on the floor) and reads.
DOCK_STEP_DEG = 4.0
DOCK_MIN_STEP_DEG = 0.5
DOCK_DWELL_S = 0.1
# Stalled at the smallest step without the latch: wiggle each probe direction through these
# offsets (deg, each way) about the best targets; the latch is watched throughout, so a
# face that passes through the tolerance latches (chamfered pins do the same for a real
# face). ASSUMPTION, tuned.
DOCK_WIGGLE_DEG = (1.0, 2.0, 3.0, 4.5)
DOCK_TIMEOUT_S = 20.0  # simulated seconds before a dock event fails
# Nothing heard at the start: scan the targets of the first two joints (the active
# module's and the next one's) on a square spiral of 8 deg steps out to +-32 deg (80
# points, 8 s at the dwell) until the target's emitter is heard. ASSUMPTION, tuned.
DOCK_SCAN_STEP_DEG = 8.0
DOCK_SCAN_POINTS = 4
# Aiming by the robot's kinematics before the IR search (control/aim.py): the face is
# brought first DOCK_AIM_STANDOFFS_M[0] out along the target's normal, then onto it, then
# pressed 3 mm past it (flat faces pressed together turn square); each stage re-read and
# corrected DOCK_AIM_ROUNDS times, DOCK_AIM_HOLD_S each (the servos slew 60 deg in 0.1 s;
# the targets are ramped over the first half, the rest lets the chain settle). ASSUMPTION,
# chosen on seeds 0-9 of scripts/bench_docking.py: at 5-9 modules 100 of 100 docked with
# the press, 99 without (four standoffs and 2 rounds, or the pair twice, fewer).
DOCK_AIM_STANDOFFS_M = (0.02, 0.0, -0.003)
DOCK_AIM_ROUNDS = 3
DOCK_AIM_HOLD_S = 0.4
# The snake's curl (docking.curl_targets) leaves the head this far short per controlled
# joint: 8 deg on three yaws puts the head ~95 mm and ~38 deg off the tail's face, outside
# the receiver's cone, so the approach starts with the scan. ASSUMPTION, a choice.
CURL_STANDOFF_DEG = 8.0
# The standing curl (docking.standing_curl_stages): a snake bends four pitch joints by
# 90 deg into a standing rectangle whose lifts its servos can make (docking.lift_torques
# against SERVO_TORQUE: with 0.22 N*m only a 6-snake's 2L x L), the top corners first
# (STAND_ENDS_S ramp), then the two corners by the floor (STAND_LIFT_S ramp: slow, the lift
# is near the servo's torque). ASSUMPTION, found in simulation (a hexagon curl needs
# 0.4 N*m, measured).
STAND_CORNER_DEG = 90.0
STAND_ENDS_S = 1.0
STAND_LIFT_S = 3.0
CURL_SECONDS = 1.0  # simulated seconds the open-loop curl is given before the approach
# Docking onto another robot's module (control/merge_dock.py). ASSUMPTION, chosen on seed 0
# of scripts/bench_merge_dock.py (10 placements): the arm is the yaws of the active module
# and the two behind it; the face is first drawn MERGE_RETRACT_M back (a straight chain
# cannot push its face forwards) over MERGE_RETRACT_S; every move ramps its targets over
# MERGE_RAMP_S (a step slid the chain's far end 3.4 mm, this ramp 0.6 mm) and holds
# MERGE_HOLD_S (scans) or MERGE_REACH_HOLD_S (moves onto a standoff, each re-aimed
# MERGE_CORRECTIONS times by where the face went). The first scan: face offsets of +-15 mm
# by turns of +-24 deg, 5 x 5, the module looked for within 6 cm of a point
# MERGE_LOOK_AHEAD_M ahead. Then stages (search span m, grid step m, standoff m, the scan
# there: offset m, turn deg, points per axis; None: press from there), each fitting the
# newest MERGE_KEEP_READINGS readings (the far end still slides a few mm over a dock);
# the press goes MERGE_PRESS_M past the face, then sweeps MERGE_WIGGLE (m, deg) through the
# latch's tolerance.
MERGE_ARM_MODULES = 3
MERGE_RETRACT_M = 0.05
MERGE_RETRACT_S = 1.0
# The bend drawn back into, of the two mirror images (the yaws of the active module and the
# two behind it, deg, the solve's first guess): on seed 0 of the bench this one docked 9 of
# 10, its mirror image (-30, 60, -10) 8 of 10; each missed only modules turned towards one
# side (the mirror image's misses +9 to +20 deg, this one's -20).
MERGE_BEND_DEG = (30.0, -60.0, 10.0)
MERGE_RAMP_S = 0.3
MERGE_HOLD_S = 0.12
MERGE_REACH_HOLD_S = 0.2
MERGE_CORRECTIONS = 3
MERGE_FIRST_SCAN = (0.015, 24.0, 5)
MERGE_LOOK_AHEAD_M = 0.08
MERGE_STAGES = ((0.06, 0.004, 0.012, (0.004, 6.0, 3)), (0.02, 0.0015, 0.006, (0.003, 4.0, 3)),
                (0.01, 0.001, 0.004, None))
MERGE_KEEP_READINGS = 18
MERGE_PRESS_M = 0.007
MERGE_WIGGLE = ((0.001, 0.0), (-0.001, 0.0), (0.002, 0.0), (-0.002, 0.0), (0.0, 2.0),
                (0.0, -2.0), (0.001, 2.0), (-0.001, -2.0), (0.001, -2.0), (-0.001, 2.0))
MERGE_TIMEOUT_S = 40.0  # simulated seconds before a merge dock gives up
# Crawling to another robot's module before that dock (control/approach.py). ASSUMPTION,
# chosen on a few probe placements (0.2-0.5 m, and 3-9 cm ahead of the drawn-back face),
# not on the bench (scripts/bench_merge.py). The host's gait crawls face first at
# APPROACH_AMPLITUDE_SCALE of its amplitudes, the arm held bent (snake8: 84 mm in 6
# cycles, so APPROACH_STRIDE_M a cycle, measured), when the face points within
# APPROACH_LINE_DEG of the gait's line. Each cycle the yaws behind the arm are biased
# APPROACH_STEER_GAIN x the error of the line's heading (at most APPROACH_MAX_BIAS_DEG:
# 10 deg turned snake8 10-19 deg in 6 cycles and 5 deg 5-10 deg, measured; 15 deg with
# gain 1.5 overshot on the probes). The search: up to APPROACH_SEARCH_M / APPROACH_STRIDE_M
# gait cycles (0.6 m at snake8's stride), the face turned through +-APPROACH_LOOK_DEG
# (APPROACH_LOOK_POINTS turns) every APPROACH_LOOK_EVERY_M / APPROACH_STRIDE_M cycles;
# while crawling it stops when it hears APPROACH_HEAR
# (the strength on axis at 10 cm: fits from farther were poor) or the reading falls below
# APPROACH_FALLING of its peak (passing by). Each stop scans (MERGE_FIRST_SCAN) and fits
# the module within APPROACH_SPAN_M of a point APPROACH_LOOK_AHEAD_M ahead; the dock takes
# over within APPROACH_READY_M ahead, APPROACH_READY_SIDE_M to a side and
# APPROACH_READY_TURN_DEG turned (its bench: 1.5-3.5 cm ahead, +-20 deg; it reached 45 mm
# sideways); in line it crawls on towards a point APPROACH_STOP_M short; otherwise it
# steers the arm's base for where the face stands APPROACH_STOP_M off, by way of a point
# APPROACH_LEAD x (distance - APPROACH_LEAD_FROM_M) behind that along its line; at most
# APPROACH_MAX_CYCLES between fixes. Too close but not lined up, it backs off
# APPROACH_BACK_CYCLES (at most APPROACH_BACK_OFFS times); nothing heard in a scan,
# it crawls a cycle and looks again (APPROACH_LOST_SCANS times).
APPROACH_AMPLITUDE_SCALE = 0.5
APPROACH_STRIDE_M = 0.014
APPROACH_LINE_DEG = 30.0
APPROACH_SEARCH_M = 0.6
APPROACH_LOOK_EVERY_M = 0.08
APPROACH_LOOK_DEG = 45.0
APPROACH_LOOK_POINTS = 5
APPROACH_HEAR = 1.0 / (1.0 + (0.10 / IR_STRENGTH_NEAR) ** 2)
APPROACH_FALLING = 0.8
APPROACH_LOOK_AHEAD_M = 0.09
APPROACH_SPAN_M = 0.09
APPROACH_GRID_M = 0.004
APPROACH_STOP_M = 0.025
APPROACH_MAX_CYCLES = 4.0
APPROACH_STEER_GAIN = 1.0
APPROACH_MAX_BIAS_DEG = 8.0
APPROACH_READY_M = 0.035
APPROACH_READY_SIDE_M = 0.045
APPROACH_READY_TURN_DEG = 25.0
APPROACH_LEAD = 0.3
APPROACH_LEAD_FROM_M = 0.06
APPROACH_BACK_OFFS = 3
APPROACH_BACK_CYCLES = 4.0
APPROACH_LOST_SCANS = 2
APPROACH_TIMEOUT_S = 120.0  # simulated seconds of crawling and scanning before it gives up
# Link protocol over the IR pair. ASSUMPTION: 9600 baud 8N1 serial (10 bits per byte),
# 1 ms processing per hop in the module firmware.
IR_BIT_RATE = 9600.0  # bit/s
IR_BITS_PER_BYTE = 10
HOP_LATENCY = 0.001  # s
# ASSUMPTION: s a sender waits, after the end of its frame, for the answer (the ack of a
# relayed frame, the ID reply to a GETID) before sending again.
MESSAGE_TIMEOUT = 0.050
# Retransmissions per hop (link-level stop-and-wait ARQ; GETID probes alike). ASSUMPTION,
# sized for 30% loss: an attempt succeeds when frame and answer both arrive, 0.7**2 = 0.49,
# so a hop fails with 0.51**(1 + MAX_RETRIES) = 7e-7; a 30-module snake discovered from one
# end needs ~1000 hop exchanges, so the whole run fails with probability below 1e-3. Also
# bounds the time a free port is probed: (1 + MAX_RETRIES) timeouts.
MAX_RETRIES = 20
# End-to-end repeats of a GETADJLIST the host gets no answer to. ASSUMPTION: per-hop ARQ
# already makes hop failures rare; one repeat covers a transient, not a dead module.
E2E_RETRIES = 1
# Frame layout. ASSUMPTION: start byte, type, sequence number, checksum around each
# payload; module IDs 2 bytes (0xFFFF = "no module"); source routes packed 2 bits per port
# behind a 1-byte length.
FRAME_OVERHEAD_BYTES = 4
# ASSUMPTION: the type byte of the header has spare bits for two flags, so neither changes a
# frame's size: DOCKED on an ID answer or a watch probe ("I send through my active port and
# its latch is closed", read from the latch sensor) and WATCH on a topology-watch GETID and
# its answer. A watch GETID carries its sender's ID (ID_BYTES more than a plain GETID).
# A change report (CHANGED) is a type of its own: origin ID, the 4 port IDs, one byte
# with a bit per port that went silent while docked.
SILENT_MASK_BYTES = 1
ID_BYTES = 2
MAX_MODULE_ID = 2 ** (8 * ID_BYTES) - 2  # the all-ones ID encodes "no module"; 0 is the host
PORTS_PER_BYTE = 4

# --- Topology watch (watch.py) ------------------------------------------------------------
# ASSUMPTION: every powered module re-probes each of its ports (GETID with the WATCH flag)
# once per WATCH_PERIOD, its phase fixed by its ID (WATCH_PHASE_STEP, the golden ratio's
# fraction, spreads any set of IDs over the period) so modules do not all probe at once.
WATCH_PERIOD = 0.6  # s
WATCH_PHASE_STEP = 0.6180339887
# ASSUMPTION: a watch probe waits WATCH_TIMEOUT after its frame for the answer: the answer
# comes 2 * HOP_LATENCY + 6.25 ms (6-byte ID) after it, later only while the neighbour's
# transmitter on that port is busy (the longest frame a module sends, a 25-byte ADJLIST, is
# 26 ms; an answer that comes late still counts while the port is being probed). Shorter than
# MESSAGE_TIMEOUT so that more repeats fit into one period.
WATCH_TIMEOUT = 0.025
# ASSUMPTION: a docked port is declared lost after 1 + WATCH_RETRIES silent attempts. At 30%
# loss an attempt fails with 1 - 0.7**2 = 0.51, so a false "lost" has probability
# 0.51**15 = 4.1e-5 per docked port and round; the quadruped's 11 docked port ends (5 docks
# both ways, the host cable) make 33 rounds in 20 s: 0.015 false alarms per 20 s (the
# suggested 10 repeats would give 0.51**11 = 6e-4, 0.22 per 20 s). A round of silent
# attempts lasts 15 * (4.2 ms GETID + WATCH_TIMEOUT) = 0.44 s, shorter than WATCH_PERIOD,
# so a lost dock is declared at most WATCH_PERIOD + 0.44 s after it goes, which leaves the
# change report 0.16 s (ARQ repeats at 30% loss) to reach the host within 2 periods.
WATCH_RETRIES = 14
# ASSUMPTION: a port outside the docked view (free, or a stray link) is probed with at most
# WATCH_FREE_RETRIES repeats: silence there changes nothing, and an answer only tells of a
# stray face or of a new dock, which its active end announces anyway (its latch sensor makes
# it probe port 1 at once, with WATCH_RETRIES since a dock is expected there, and that probe
# carries DOCKED, which the passive end takes as its answer). So one attempt is enough.
WATCH_FREE_RETRIES = 0
# ASSUMPTION: ports outside the docked view are probed only every WATCH_FREE_EVERY-th round
# (2.4 s), except a module's own port 1 while its latch is closed (a dock is expected there):
# the module that latches sees its new dock in its next round, and a module that hears a
# watch probe on a port outside its view probes that port back at once, so the other end
# is current within one round too. This halves the watch's frames on a snake.
WATCH_FREE_EVERY = 4
# ASSUMPTION: a dock costs one exchange per period, the one its active end (port 1) makes:
# the watch probe carries the prober's ID and DOCKED flag, so the passive end takes it as its
# own answer and does not probe back. The passive end probes for itself when no probe has
# come WATCH_PERIOD + WATCH_HEARD_SLACK after the last one: two lost attempts of the active
# end (2 * (6.25 ms GETID with its ID + WATCH_TIMEOUT) = 62.5 ms), so at 30% loss it probes
# needlessly in 0.3**3 = 2.7% of periods, and a silent active end is declared lost at most
# WATCH_PERIOD + 0.07 + 15 * 31.25 ms = 1.14 s after its last probe, within 2 periods.
WATCH_HEARD_SLACK = 0.07  # s
# ASSUMPTION: the passive end, its active end's probe having failed to come, declares the dock
# lost after 1 + WATCH_MISSED_RETRIES silent attempts. The missing probe is evidence already:
# at 30% loss the active end's 3 attempts within the slack all miss with 0.3**3 = 0.027, so
# 10 attempts (0.027 * 0.51**10 = 3.2e-5) keep a false alarm as rare as a docked port's 15
# (0.51**15 = 4.1e-5), 0.16 s sooner.
WATCH_MISSED_RETRIES = 9


def face_frame(port: int) -> np.ndarray:
    """3x3 rotation whose columns are (normal, lateral, up) of a port face, module frame."""
    n = np.array(PORT_GEOMETRY[port].normal)
    up = np.array([0.0, 0.0, 1.0])
    lateral = np.cross(up, n)
    return np.column_stack([n, lateral, up])


def ir_sites(port: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (emitter, receiver) of a port's IR pair in the module frame."""
    c = np.array(PORT_GEOMETRY[port].center)
    lateral = face_frame(port)[:, 1]
    return c + IR_OFFSET * lateral, c - IR_OFFSET * lateral


def joint_range(joint: str) -> tuple[float, float]:
    """A joint's range in radians."""
    lo, hi = JOINT_RANGE_DEG[joint]
    return math.radians(lo), math.radians(hi)
