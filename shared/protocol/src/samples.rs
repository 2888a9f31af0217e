//! The samples. Each is `#[repr(C)]`, `Copy`, pointer-free, laid out without implicit padding
//! (explicit `reserved` fields, always zero) and named for iceoryx2 with a versioned type name.
//!
//! What the header's cycle `k` means differs per sample and is said on each type.

use iceoryx2::prelude::ZeroCopySend;

use crate::header::Header;
use crate::validate::{
    Field, MAX_ABS_ACCELERATION, MAX_ABS_ANGLE, MAX_ABS_BELT_SPEED, MAX_ABS_BELT_WEIGHT_RATE,
    MAX_ABS_TORQUE, MAX_ABS_VELOCITY, ValidationError, check_bounded, check_finite, check_joints,
};
use crate::{CONVEYORS_MAX, JOINTS};
use delta_law::ControllerKind;

/// How [`ControllerStatus::error`] is formed, as a literal so that the field's documentation, the
/// JSON Schema's description and [`ControllerStatus::ERROR_DEFINITION`] all say this one statement.
macro_rules! error_definition {
    () => {
        "q - q_ref"
    };
}
#[cfg(feature = "json")]
pub(crate) use error_definition;

/// Setpoints carried by one [`SetpointChunk`]: 32 cycles, 8 ms at a 4 kHz bus.
pub const SETPOINT_CHUNK_LEN: usize = 32;

/// Defines a field-less enum carried as an integer code, with `code()` and `from_code()`.
macro_rules! coded_enum {
    ($(#[$meta:meta])* $name:ident : $repr:ty { $($(#[$vmeta:meta])* $variant:ident = $code:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $code,)+
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            pub const fn code(self) -> $repr {
                self as $repr
            }

            pub const fn from_code(code: $repr) -> Option<Self> {
                match code {
                    $($code => Some($name::$variant),)+
                    _ => None,
                }
            }
        }
    };
}

coded_enum! {
    /// What the controller is doing (`ControllerStatus::mode`).
    ControllerMode: u8 {
        /// Ports open, waiting for the first fresh state and setpoints.
        Starting = 1,
        /// Following the planner's setpoints.
        Tracking = 2,
        /// The planner is gone: running out the buffered setpoints.
        RunningOut = 3,
        /// Holding a reference at rest (buffer run out, or no planner yet).
        Holding = 4,
        /// Still commanding, with a degraded policy after deadline misses.
        Degraded = 5,
        /// Controlled stop: no torque commanded any more; see the fault record.
        Stopped = 6,
        /// The I/O process holds the drives in a latched fault (its record is in `fault`): no
        /// torque, the law's state frozen as at the trip; after the reset the controller resumes
        /// at rest on the measured pose (published in `reference`).
        Frozen = 7,
    }
}

coded_enum! {
    /// The controller's verdict on the newest planner (`ControllerStatus::planner_verdict`).
    PlannerVerdict: u8 {
        /// No planner seen yet.
        NoPlanner = 0,
        Accepted = 1,
        /// First setpoint not continuous with the current reference.
        RejectedDiscontinuous = 2,
        /// First setpoint's cycle already past.
        RejectedLate = 3,
        /// Chunk not contiguous with the buffered stream.
        RejectedGap = 4,
        /// Chunk failed `validate()`.
        RejectedInvalid = 5,
    }
}

coded_enum! {
    /// The I/O process's torque watchdog (`IoStatus::watchdog`).
    WatchdogState: u8 {
        /// No torque seen since start or reset: drives held at zero torque.
        Disarmed = 1,
        /// Fresh torque arriving within the configured time.
        Armed = 2,
        /// Tripped and latched: drives in the safe state until an explicit reset.
        Tripped = 3,
    }
}

coded_enum! {
    /// What the I/O process drives (`IoStatus::backend`).
    BackendKind: u8 {
        Simulation = 1,
        EtherCat = 2,
    }
}

coded_enum! {
    /// How the I/O process keeps time (`IoStatus::clock`).
    ClockKind: u8 {
        /// Absolute-deadline sleeps on CLOCK_MONOTONIC.
        Realtime = 1,
        /// Steps only when the torque of the cycle has arrived.
        Lockstep = 2,
    }
}

coded_enum! {
    /// Why a process stopped or degraded (`FaultRecord::code`).
    FaultCode: u16 {
        None = 0,
        /// Too many deadline misses for the configured policy.
        DeadlineMiss = 1,
        TorqueLimit = 2,
        PositionLimit = 3,
        VelocityLimit = 4,
        /// A singularity measure crossed its threshold (CONTROL.md §2.6).
        Singularity = 5,
        /// A received or computed value was not finite; `value` may be NaN.
        NonFiniteInput = 6,
        /// A received sample failed `validate()`; `value` may be NaN.
        InvalidSample = 7,
        /// Joint state stopped arriving (I/O process dead or stalled).
        StaleState = 8,
        /// No fresh torque for the watchdog time.
        TorqueTimeout = 9,
        /// A drive reported a fault (CiA 402).
        DriveFault = 10,
        /// Bus error: lost frames, working-counter mismatch.
        BusError = 11,
        /// A setpoint rides a conveyor whose encoder count the state does not carry; `value` is
        /// the conveyor's index, `limit` the number of counts the state carries.
        BeltNotMeasured = 12,
        /// The controller's momentum observer saw an external torque: `value` is the residual
        /// r of `joint` [N·m], `limit` its threshold (`[controller.collision]`). Not a safety
        /// function.
        Collision = 13,
    }
}

coded_enum! {
    /// The machine check at controller start (`ControllerStatus::machine_verdict`): `deltactl
    /// doctor`'s fast checks.
    MachineVerdict: u8 {
        /// The controller did not run the check.
        NotRun = 0,
        /// Fit for real-time control.
        Fit = 1,
        /// Runs, with more jitter or less margin than it should have.
        Degraded = 2,
        /// The cell cannot run in real time as configured.
        Unfit = 3,
    }
}

impl MachineVerdict {
    /// How a status display says it: `not run`, `fit`, `degraded`, `unfit`.
    pub const fn text(self) -> &'static str {
        match self {
            MachineVerdict::NotRun => "not run",
            MachineVerdict::Fit => "fit",
            MachineVerdict::Degraded => "degraded",
            MachineVerdict::Unfit => "unfit",
        }
    }
}

/// `FaultRecord::joint` when the fault concerns no particular joint.
pub const NO_JOINT: u8 = u8::MAX;

/// A latched fault with the numbers a user needs: which limit, on which joint, when, by how much.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::FaultRecord/v1")]
pub struct FaultRecord {
    /// Cycle in which the fault was detected.
    pub cycle: u64,
    /// The offending value (NaN allowed for `NonFiniteInput` and `InvalidSample`).
    pub value: f64,
    /// The limit it breached (0 when there is none).
    pub limit: f64,
    /// A [`FaultCode`].
    pub code: u16,
    /// Joint index, or [`NO_JOINT`].
    pub joint: u8,
    pub reserved: [u8; 5],
}

impl FaultRecord {
    /// No fault.
    pub const NONE: Self = Self {
        cycle: 0,
        value: 0.0,
        limit: 0.0,
        code: 0,
        joint: NO_JOINT,
        reserved: [0; 5],
    };

    pub const fn new(
        code: FaultCode,
        cycle: u64,
        joint: Option<u8>,
        value: f64,
        limit: f64,
    ) -> Self {
        let joint = match joint {
            Some(j) => j,
            None => NO_JOINT,
        };
        Self {
            cycle,
            value,
            limit,
            code: code as u16,
            joint,
            reserved: [0; 5],
        }
    }

    /// The fault code; `None` for a code this build does not know.
    pub const fn fault_code(&self) -> Option<FaultCode> {
        FaultCode::from_code(self.code)
    }

    pub fn is_fault(&self) -> bool {
        self.code != FaultCode::None as u16
    }

    pub fn validate(&self, sample: &'static str) -> Result<(), ValidationError> {
        let Some(code) = self.fault_code() else {
            return Err(ValidationError::UnknownCode {
                sample,
                field: "fault.code",
                code: u32::from(self.code),
            });
        };
        if self.joint != NO_JOINT && usize::from(self.joint) >= JOINTS {
            return Err(ValidationError::UnknownCode {
                sample,
                field: "fault.joint",
                code: u32::from(self.joint),
            });
        }
        if !matches!(code, FaultCode::NonFiniteInput | FaultCode::InvalidSample) {
            check_finite(sample, Field::scalar("fault.value"), self.value)?;
        }
        check_finite(sample, Field::scalar("fault.limit"), self.limit)
    }
}

/// "PositionLimit at cycle 51 on joint 2: value 1.35, limit 1.3" (joints counted from 1, as on
/// the machine's nameplate).
impl std::fmt::Display for FaultRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.fault_code() {
            Some(code) => write!(f, "{code:?}")?,
            None => write!(f, "unknown fault code {}", self.code)?,
        }
        write!(f, " at cycle {}", self.cycle)?;
        if usize::from(self.joint) < JOINTS {
            write!(f, " on joint {}", self.joint + 1)?;
        }
        write!(f, ": value {}, limit {}", self.value, self.limit)
    }
}

fn code_of<T>(
    sample: &'static str,
    field: &'static str,
    code: u8,
    decode: fn(u8) -> Option<T>,
) -> Result<T, ValidationError> {
    decode(code).ok_or(ValidationError::UnknownCode {
        sample,
        field,
        code: u32::from(code),
    })
}

/// Joint state measured by the I/O process. Header `k`: the I/O cycle in which it was sampled.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::JointState/v2")]
pub struct JointState {
    pub header: Header,
    /// Joint angles (rad).
    pub q: [f64; JOINTS],
    /// Joint velocities (rad/s).
    pub qdot: [f64; JOINTS],
    /// Measured (sim: applied) joint torque (N·m).
    pub tau_measured: [f64; JOINTS],
    /// Encoder counts of the cell's conveyors (`[[conveyors]]` in order), latched with the
    /// joints: 32-bit counters that wrap. Entries from `belts` on are 0.
    pub belt_counts: [u32; CONVEYORS_MAX],
    /// How many of `belt_counts` are read.
    pub belts: u32,
    pub reserved: u32,
}

impl JointState {
    pub const NAME: &'static str = "JointState";

    pub const fn new(
        header: Header,
        q: [f64; JOINTS],
        qdot: [f64; JOINTS],
        tau_measured: [f64; JOINTS],
    ) -> Self {
        Self {
            header,
            q,
            qdot,
            tau_measured,
            belt_counts: [0; CONVEYORS_MAX],
            belts: 0,
            reserved: 0,
        }
    }

    /// The same state with the belt counts `counts` (one per conveyor; past
    /// [`CONVEYORS_MAX`] they are not carried).
    pub fn with_belts(self, counts: &[u32]) -> Self {
        let mut all = [0; CONVEYORS_MAX];
        let n = counts.len().min(CONVEYORS_MAX);
        all[..n].copy_from_slice(&counts[..n]);
        // n ≤ CONVEYORS_MAX = 4: fits a u32.
        self.with_belt_counts(all, n as u32)
    }

    /// The same state with the first `belts` of `counts` (at most [`CONVEYORS_MAX`]); the
    /// others are zeroed, as the layout promises.
    pub fn with_belt_counts(mut self, counts: [u32; CONVEYORS_MAX], belts: u32) -> Self {
        let n = (belts as usize).min(CONVEYORS_MAX);
        self.belt_counts = [0; CONVEYORS_MAX];
        self.belt_counts[..n].copy_from_slice(&counts[..n]);
        // n ≤ CONVEYORS_MAX = 4: fits a u32.
        self.belts = n as u32;
        self
    }

    /// Conveyor `belt`'s count, if the state carries it.
    pub fn belt_count(&self, belt: usize) -> Option<u32> {
        (belt < self.belts as usize).then(|| self.belt_counts[belt])
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        if self.belts as usize > CONVEYORS_MAX {
            return Err(ValidationError::IndexTooLarge {
                sample: Self::NAME,
                field: Field::scalar("belts"),
                value: self.belts,
                limit: CONVEYORS_MAX as u32 + 1,
            });
        }
        check_joints(Self::NAME, "q", None, &self.q, MAX_ABS_ANGLE)?;
        check_joints(Self::NAME, "qdot", None, &self.qdot, MAX_ABS_VELOCITY)?;
        check_joints(
            Self::NAME,
            "tau_measured",
            None,
            &self.tau_measured,
            MAX_ABS_TORQUE,
        )
    }
}

/// Torque computed by the controller. Header `k`: the cycle of the [`JointState`] it answers; the
/// I/O process applies it at cycle `k + 1`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::TorqueCommand/v1")]
pub struct TorqueCommand {
    pub header: Header,
    /// Epoch of the I/O process whose state this answers: a torque computed from a previous I/O
    /// process's state is not applied by its successor.
    pub state_epoch: u64,
    /// Joint torques (N·m).
    pub tau: [f64; JOINTS],
}

impl TorqueCommand {
    pub const NAME: &'static str = "TorqueCommand";

    pub const fn new(header: Header, state_epoch: u64, tau: [f64; JOINTS]) -> Self {
        Self {
            header,
            state_epoch,
            tau,
        }
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        if self.state_epoch == 0 {
            return Err(ValidationError::MissingEpoch {
                sample: "TorqueCommand.state_epoch",
            });
        }
        check_joints(Self::NAME, "tau", None, &self.tau, MAX_ABS_TORQUE)
    }
}

/// One cycle's joint reference.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("delta::JointSetpoint/v1")]
pub struct JointSetpoint {
    /// (rad)
    pub q: [f64; JOINTS],
    /// (rad/s)
    pub qdot: [f64; JOINTS],
    /// (rad/s²)
    pub qddot: [f64; JOINTS],
}

impl JointSetpoint {
    pub const ZERO: Self = Self {
        q: [0.0; JOINTS],
        qdot: [0.0; JOINTS],
        qddot: [0.0; JOINTS],
    };

    /// At rest at `q`.
    pub const fn at_rest(q: [f64; JOINTS]) -> Self {
        Self {
            q,
            qdot: [0.0; JOINTS],
            qddot: [0.0; JOINTS],
        }
    }

    fn validate(&self, sample: &'static str, prefix: Prefix) -> Result<(), ValidationError> {
        let (q, qdot, qddot, point) = match prefix {
            Prefix::Point(p) => ("q", "qdot", "qddot", Some(p)),
            Prefix::Reference => ("reference.q", "reference.qdot", "reference.qddot", None),
        };
        check_joints(sample, q, point, &self.q, MAX_ABS_ANGLE)?;
        check_joints(sample, qdot, point, &self.qdot, MAX_ABS_VELOCITY)?;
        check_joints(sample, qddot, point, &self.qddot, MAX_ABS_ACCELERATION)
    }
}

#[derive(Clone, Copy)]
enum Prefix {
    Point(u16),
    Reference,
}

/// How one cycle's reference rides a conveyor: the reference follows the belt's measured
/// deviation from the plan's forecast, `weight` of it (docs/CONTROL.md §5.1.1).
/// All zero: a reference fixed in the base frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("delta::BeltRide/v1")]
pub struct BeltRide {
    /// How much of the belt's deviation the reference takes, 0..=1: 0 fixed in the base frame,
    /// 1 moving with the belt.
    pub weight: f64,
    /// d(weight)/dt (1/s).
    pub weight_rate: f64,
    /// The belt speed the plan assumed at this cycle (m/s).
    pub speed_mps: f64,
    /// The encoder count the plan assumed at this cycle (32 bits, wrapping).
    pub count: u32,
    /// The conveyor, an index into `[[conveyors]]`.
    pub conveyor: u32,
}

impl BeltRide {
    /// No ride: the reference is fixed in the base frame.
    pub const NONE: Self = Self {
        weight: 0.0,
        weight_rate: 0.0,
        speed_mps: 0.0,
        count: 0,
        conveyor: 0,
    };

    /// Whether the belt's measurement enters the reference at all.
    pub fn rides(&self) -> bool {
        self.weight != 0.0 || self.weight_rate != 0.0
    }

    fn validate(&self, sample: &'static str, point: u16) -> Result<(), ValidationError> {
        let field = |name| Field {
            name,
            point: Some(point),
            joint: None,
        };
        check_bounded(sample, field("rides.weight"), self.weight, 1.0)?;
        if self.weight < 0.0 {
            return Err(ValidationError::OutOfInterval {
                sample,
                field: field("rides.weight"),
                value: self.weight,
                min: 0.0,
                max: 1.0,
            });
        }
        check_bounded(
            sample,
            field("rides.weight_rate"),
            self.weight_rate,
            MAX_ABS_BELT_WEIGHT_RATE,
        )?;
        check_bounded(
            sample,
            field("rides.speed_mps"),
            self.speed_mps,
            MAX_ABS_BELT_SPEED,
        )?;
        if self.conveyor as usize >= CONVEYORS_MAX {
            return Err(ValidationError::IndexTooLarge {
                sample,
                field: field("rides.conveyor"),
                value: self.conveyor,
                limit: CONVEYORS_MAX as u32,
            });
        }
        Ok(())
    }
}

/// Setpoints for `count` consecutive future cycles starting at `first_cycle`, from the planner.
/// Header `k`: the newest controller cycle the planner had seen in `ctrl/status` when it wrote
/// the chunk (so `first_cycle - k` is its lead). Only `points[..count]` are meaningful.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::SetpointChunk/v2")]
pub struct SetpointChunk {
    pub header: Header,
    /// Cycle of `points[0]`.
    pub first_cycle: u64,
    /// Valid points, `1..=SETPOINT_CHUNK_LEN`.
    pub count: u32,
    pub reserved: u32,
    pub points: [JointSetpoint; SETPOINT_CHUNK_LEN],
    /// How each point rides a conveyor (`rides[i]` with `points[i]`).
    pub rides: [BeltRide; SETPOINT_CHUNK_LEN],
}

impl SetpointChunk {
    pub const NAME: &'static str = "SetpointChunk";

    /// A chunk with no valid points (count 0): fill `points` and `count`, then send.
    pub const fn empty(header: Header, first_cycle: u64) -> Self {
        Self {
            header,
            first_cycle,
            count: 0,
            reserved: 0,
            points: [JointSetpoint::ZERO; SETPOINT_CHUNK_LEN],
            rides: [BeltRide::NONE; SETPOINT_CHUNK_LEN],
        }
    }

    /// The valid points.
    pub fn valid_points(&self) -> &[JointSetpoint] {
        let n = (self.count as usize).min(SETPOINT_CHUNK_LEN);
        &self.points[..n]
    }

    /// The cycle after the last valid point.
    pub const fn end_cycle(&self) -> u64 {
        self.first_cycle.saturating_add(self.count as u64)
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        if self.count == 0 || self.count as usize > SETPOINT_CHUNK_LEN {
            return Err(ValidationError::SetpointCount {
                count: self.count,
                max: SETPOINT_CHUNK_LEN as u32,
            });
        }
        if self
            .first_cycle
            .checked_add(u64::from(self.count))
            .is_none()
        {
            return Err(ValidationError::CycleOverflow {
                first_cycle: self.first_cycle,
                count: self.count,
            });
        }
        for (i, p) in self.valid_points().iter().enumerate() {
            // i < SETPOINT_CHUNK_LEN = 32: fits a u16.
            p.validate(Self::NAME, Prefix::Point(i as u16))?;
            self.rides[i].validate(Self::NAME, i as u16)?;
        }
        Ok(())
    }
}

/// The controller's per-cycle report. Header `k`: the cycle whose torque it just published.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::ControllerStatus/v1")]
pub struct ControllerStatus {
    pub header: Header,
    /// The reference the controller tracked in this cycle (a new planner plans from here).
    pub reference: JointSetpoint,
    #[doc = concat!("Tracking error ", error_definition!(), ": measured minus reference (rad).")]
    pub error: [f64; JOINTS],
    /// The law's sliding variable (zero for PID and FOPID).
    pub sliding: [f64; JOINTS],
    /// Adaptive estimate B̂0 (ABF-NTSMC; zero otherwise) (N·m).
    pub b0: f64,
    /// Adaptive estimate B̂1 (ABF-NTSMC; zero otherwise).
    pub b1: f64,
    /// Wake-up latency of this cycle: from the state's arrival (or the timer's deadline) to the
    /// controller running (ns).
    pub wake_latency_ns: u64,
    /// Time spent computing this cycle's torque (ns).
    pub compute_ns: u64,
    /// Time left before the deadline when the torque was published; negative on a miss (ns).
    pub slack_ns: i64,
    /// Deadline misses since start.
    pub deadline_misses: u64,
    /// Epoch of the planner whose setpoints are in the buffer (0: none).
    pub planner_epoch: u64,
    /// First cycle not covered by buffered setpoints.
    pub setpoints_end: u64,
    /// The latched fault, if any.
    pub fault: FaultRecord,
    /// Deadline misses in a row, up to this cycle.
    pub consecutive_misses: u32,
    /// A [`ControllerKind`] code.
    pub law: u8,
    /// A [`ControllerMode`] code.
    pub mode: u8,
    /// A [`PlannerVerdict`] code.
    pub planner_verdict: u8,
    /// A [`MachineVerdict`] code: the machine check at controller start. A degraded machine is
    /// visible on the bus, not only in a log.
    pub machine_verdict: u8,
}

impl ControllerStatus {
    /// How [`ControllerStatus::error`] is formed, in the words the logs' schemas and the plots
    /// label it with: positive where the robot is past its reference.
    pub const ERROR_DEFINITION: &'static str = error_definition!();

    pub const NAME: &'static str = "ControllerStatus";

    /// A status with everything zero but the header, law and mode.
    pub const fn new(header: Header, law: ControllerKind, mode: ControllerMode) -> Self {
        Self {
            header,
            reference: JointSetpoint::ZERO,
            error: [0.0; JOINTS],
            sliding: [0.0; JOINTS],
            b0: 0.0,
            b1: 0.0,
            wake_latency_ns: 0,
            compute_ns: 0,
            slack_ns: 0,
            deadline_misses: 0,
            planner_epoch: 0,
            setpoints_end: 0,
            fault: FaultRecord::NONE,
            consecutive_misses: 0,
            law: law as u8,
            mode: mode as u8,
            planner_verdict: PlannerVerdict::NoPlanner as u8,
            machine_verdict: 0,
        }
    }

    pub fn law(&self) -> Result<ControllerKind, ValidationError> {
        code_of(Self::NAME, "law", self.law, ControllerKind::from_code)
    }

    pub fn mode(&self) -> Result<ControllerMode, ValidationError> {
        code_of(Self::NAME, "mode", self.mode, ControllerMode::from_code)
    }

    pub fn planner_verdict(&self) -> Result<PlannerVerdict, ValidationError> {
        code_of(
            Self::NAME,
            "planner_verdict",
            self.planner_verdict,
            PlannerVerdict::from_code,
        )
    }

    pub fn machine_verdict(&self) -> Result<MachineVerdict, ValidationError> {
        code_of(
            Self::NAME,
            "machine_verdict",
            self.machine_verdict,
            MachineVerdict::from_code,
        )
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        self.law()?;
        self.mode()?;
        self.planner_verdict()?;
        self.machine_verdict()?;
        self.reference.validate(Self::NAME, Prefix::Reference)?;
        check_joints(Self::NAME, "error", None, &self.error, 2.0 * MAX_ABS_ANGLE)?;
        for (j, &s) in self.sliding.iter().enumerate() {
            check_finite(Self::NAME, Field::joint("sliding", j as u8), s)?;
        }
        check_finite(Self::NAME, Field::scalar("b0"), self.b0)?;
        check_finite(Self::NAME, Field::scalar("b1"), self.b1)?;
        self.fault.validate(Self::NAME)
    }
}

/// The I/O process's per-cycle report. Header `k`: the I/O cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::IoStatus/v1")]
pub struct IoStatus {
    pub header: Header,
    /// Bus (or simulation step) period (ns).
    pub bus_period_ns: u64,
    /// Header `k` of the torque applied in this cycle (`u64::MAX`: none yet).
    pub applied_torque_cycle: u64,
    /// Timer overruns (periods skipped) since start.
    pub overruns: u64,
    /// Bus errors (lost frames, working-counter mismatches) since start.
    pub bus_errors: u64,
    /// Wake-up latency of this cycle (ns).
    pub wake_latency_ns: u64,
    /// The latched fault, if any.
    pub fault: FaultRecord,
    /// Cycles in a row without fresh torque.
    pub cycles_without_torque: u32,
    /// A [`WatchdogState`] code.
    pub watchdog: u8,
    /// A [`BackendKind`] code.
    pub backend: u8,
    /// A [`ClockKind`] code.
    pub clock: u8,
    /// Bit `j` set: drive `j` is enabled (CiA 402 Operation enabled).
    pub drives_enabled: u8,
}

impl IoStatus {
    pub const NAME: &'static str = "IoStatus";
    /// Bits allowed in `drives_enabled`.
    pub const DRIVE_BITS: u8 = (1 << JOINTS) - 1;

    pub const fn new(
        header: Header,
        backend: BackendKind,
        clock: ClockKind,
        bus_period_ns: u64,
    ) -> Self {
        Self {
            header,
            bus_period_ns,
            applied_torque_cycle: u64::MAX,
            overruns: 0,
            bus_errors: 0,
            wake_latency_ns: 0,
            fault: FaultRecord::NONE,
            cycles_without_torque: 0,
            watchdog: WatchdogState::Disarmed as u8,
            backend: backend as u8,
            clock: clock as u8,
            drives_enabled: 0,
        }
    }

    pub fn watchdog(&self) -> Result<WatchdogState, ValidationError> {
        code_of(
            Self::NAME,
            "watchdog",
            self.watchdog,
            WatchdogState::from_code,
        )
    }

    /// The fault that holds the drives in their safe state until an operator's reset: any
    /// latched fault, or a tripped watchdog (an unknown watchdog code counts as tripped).
    pub fn latched_fault(&self) -> Option<FaultRecord> {
        let tripped = self.watchdog != WatchdogState::Armed as u8
            && self.watchdog != WatchdogState::Disarmed as u8;
        match (self.fault.is_fault(), tripped) {
            (true, _) => Some(self.fault),
            (false, true) => Some(FaultRecord::new(
                FaultCode::TorqueTimeout,
                self.header.cycle,
                None,
                0.0,
                0.0,
            )),
            (false, false) => None,
        }
    }

    pub fn backend(&self) -> Result<BackendKind, ValidationError> {
        code_of(Self::NAME, "backend", self.backend, BackendKind::from_code)
    }

    pub fn clock(&self) -> Result<ClockKind, ValidationError> {
        code_of(Self::NAME, "clock", self.clock, ClockKind::from_code)
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        self.watchdog()?;
        self.backend()?;
        self.clock()?;
        if self.drives_enabled & !Self::DRIVE_BITS != 0 {
            return Err(ValidationError::InvalidBits {
                sample: Self::NAME,
                field: "drives_enabled",
                value: u32::from(self.drives_enabled),
                allowed: u32::from(Self::DRIVE_BITS),
            });
        }
        self.fault.validate(Self::NAME)
    }
}

coded_enum! {
    /// What a logger is doing (`LoggerStatus::state`).
    LoggerState: u8 {
        /// Subscribed to every service of the cell, writing.
        Logging = 1,
        /// Finalising its file and leaving: a lockstep clock stops waiting for it.
        Closing = 2,
        /// Subscribed and accounting, but not writing: the log directory's filesystem has less
        /// free space than `[logger].min_free_mib` (or refused a write); its file is closed, a
        /// new one starts when there is room (the logger's log and summary say which and why).
        DiskFull = 3,
    }
}

/// The services a logger records, in the order of [`LoggerStatus::channels`].
pub const LOGGED_CHANNELS: usize = 7;
/// Index of `io/state` in [`LoggerStatus::channels`].
pub const LOG_IO_STATE: usize = 0;
/// Index of `ctrl/torque`.
pub const LOG_CTRL_TORQUE: usize = 1;
/// Index of `plan/setpoints`.
pub const LOG_PLAN_SETPOINTS: usize = 2;
/// Index of `ctrl/status`.
pub const LOG_CTRL_STATUS: usize = 3;
/// Index of `io/status`.
pub const LOG_IO_STATUS: usize = 4;
/// Index of `vision/items`.
pub const LOG_VISION_ITEMS: usize = 5;
/// Index of `vision/status`.
pub const LOG_VISION_STATUS: usize = 6;

/// How far (in cycles) a lockstep clock that paces itself to a logger may run ahead of what the
/// logger has drained: half of a subscriber's buffer
/// ([`MAX_SUBSCRIBER_BUFFER`](crate::services::MAX_SUBSCRIBER_BUFFER)), so no buffer overflows.
pub const LOGGER_PACE_WINDOW: u64 = 128;

/// One logged service's accounting (`LoggerStatus::channels`). Cycles: the header cycle of
/// per-cycle samples, the setpoint cycles `first_cycle..first_cycle + count` of chunks; holes are
/// counted per producer epoch. The sporadic services (`vision/items`, `vision/status`) have no
/// holes: their cycles are those a camera saw something at, so `missing_cycles` and `gaps` stay 0
/// there and `saturated_drains` alone says that samples may have been lost.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("delta::LoggerChannelStatus/v1")]
pub struct LoggerChannelStatus {
    /// Samples received.
    pub received: u64,
    /// Newest cycle received (`u64::MAX`: none yet).
    pub last_cycle: u64,
    /// Cycles missing from the received sequence, whatever the cause (a producer that skipped
    /// cycles, e.g. timer overruns, or samples lost).
    pub missing_cycles: u64,
    /// Of those, the cycles that may have been lost by the logger: missing across a drain that
    /// found the subscriber's buffer full, so an overflow may have dropped them. Zero: every
    /// sample published while the logger was subscribed was logged.
    pub gaps: u64,
    /// Drains that found the subscriber's buffer full.
    pub saturated_drains: u64,
}

impl LoggerChannelStatus {
    pub const EMPTY: Self = Self {
        received: 0,
        last_cycle: u64::MAX,
        missing_cycles: 0,
        gaps: 0,
        saturated_drains: 0,
    };
}

/// A logger's report, published after every drain of its subscribers. Header `k`: the logger's
/// drain round.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("delta::LoggerStatus/v2")]
pub struct LoggerStatus {
    pub header: Header,
    /// Newest cycle `k` through which every per-cycle service (`io/state`, `ctrl/torque`,
    /// `ctrl/status`, `io/status`) has been received (`u64::MAX`: not yet). A lockstep clock
    /// pacing itself to this logger publishes state `k` only once `k <= drained_cycle +
    /// LOGGER_PACE_WINDOW`.
    pub drained_cycle: u64,
    /// Bytes written to disk so far, over all files.
    pub bytes_written: u64,
    /// Per service, in the order `io/state`, `ctrl/torque`, `plan/setpoints`, `ctrl/status`,
    /// `io/status`, `vision/items`, `vision/status` ([`LOG_IO_STATE`] ...).
    pub channels: [LoggerChannelStatus; LOGGED_CHANNELS],
    /// Files started so far (rotation).
    pub files: u32,
    /// A [`LoggerState`] code.
    pub state: u8,
    /// 1: this logger asks a lockstep clock started with `--pace-logger` to wait for it; 0: it
    /// only watches.
    pub pace: u8,
    /// Flight-recorder snapshots this logger has written (`[logger].mode = "flight"`), counting
    /// from 1 (wraps at 65 536). Reserved bytes before, so a peer that predates it reads 0: none.
    pub snapshots: u16,
}

impl LoggerStatus {
    pub const NAME: &'static str = "LoggerStatus";

    pub const fn new(header: Header, pace: bool) -> Self {
        Self {
            header,
            drained_cycle: u64::MAX,
            bytes_written: 0,
            channels: [LoggerChannelStatus::EMPTY; LOGGED_CHANNELS],
            files: 0,
            state: LoggerState::Logging as u8,
            pace: pace as u8,
            snapshots: 0,
        }
    }

    pub fn logger_state(&self) -> Result<LoggerState, ValidationError> {
        code_of(Self::NAME, "state", self.state, LoggerState::from_code)
    }

    /// Whether this logger asks a pacing lockstep clock to wait for it.
    pub const fn paces(&self) -> bool {
        self.pace == 1
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        self.logger_state()?;
        if self.pace > 1 {
            return Err(ValidationError::UnknownCode {
                sample: Self::NAME,
                field: "pace",
                code: u32::from(self.pace),
            });
        }
        Ok(())
    }
}

/// Plausibility bound on a place on a belt or across it (m): no cell's belt frame reaches farther.
pub const MAX_ABS_BELT_PLACE: f64 = 1.0e3;

/// One item a camera saw on a conveyor: where it was on the belt when the image was taken and the
/// belt's encoder count latched with that image, so that where it is now follows from the count
/// now (delta_conveyor's tracking buffer). Header `k`: the I/O cycle of the state whose count the
/// camera latched (a real vision system reports the count it latched; `k` then is the newest cycle
/// the publisher had seen). Finite by construction: a detection that is not is refused where it
/// enters the cell (delta-bridge's vision input, a camera process), counted there, and never
/// published.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("delta::DetectedItem/v1")]
pub struct DetectedItem {
    pub header: Header,
    /// The camera's identifier of the item; a duplicate sighting may repeat it or not.
    pub id: u64,
    /// Along the belt's frame, from its origin, at the latch (m).
    pub along_m: f64,
    /// Across the belt, from its centre line, positive to the left of the direction of travel (m).
    pub across_m: f64,
    /// Height of the item's top above the belt surface (m).
    pub height_m: f64,
    /// Orientation about the vertical (rad), when `has_yaw` is 1; 0 otherwise.
    pub yaw_rad: f64,
    /// The conveyor's encoder count latched with the image (32 bits, wrapping).
    pub latched_count: u32,
    /// The conveyor, an index into `[[conveyors]]`.
    pub conveyor: u16,
    /// The camera, an index into `[[cameras]]` (or the vision system's own number).
    pub camera: u16,
    /// 1: `yaw_rad` is measured; 0: the camera gives no orientation.
    pub has_yaw: u8,
    pub reserved: [u8; 7],
}

impl DetectedItem {
    pub const NAME: &'static str = "DetectedItem";

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        let s = Self::NAME;
        check_bounded(
            s,
            Field::scalar("along_m"),
            self.along_m,
            MAX_ABS_BELT_PLACE,
        )?;
        check_bounded(
            s,
            Field::scalar("across_m"),
            self.across_m,
            MAX_ABS_BELT_PLACE,
        )?;
        check_bounded(
            s,
            Field::scalar("height_m"),
            self.height_m,
            MAX_ABS_BELT_PLACE,
        )?;
        check_bounded(s, Field::scalar("yaw_rad"), self.yaw_rad, MAX_ABS_ANGLE)?;
        if self.has_yaw > 1 {
            return Err(ValidationError::UnknownCode {
                sample: s,
                field: "has_yaw",
                code: u32::from(self.has_yaw),
            });
        }
        Ok(())
    }

    /// The orientation, when measured.
    pub fn yaw(&self) -> Option<f64> {
        (self.has_yaw == 1).then_some(self.yaw_rad)
    }
}

/// A camera's progress and counts, published at every image and at least every
/// [`SETPOINT_CHUNK_LEN`] states it looked at. Header `k`: the newest I/O cycle whose belt count
/// the camera has looked at; every detection of an image latched at or before `k` has been
/// published. A lockstep planner waits for a simulated camera to be through a cycle before it
/// plans with the items seen by then, so a run does not depend on the processes' timing.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("delta::CameraStatus/v1")]
pub struct CameraStatus {
    pub header: Header,
    /// Images taken so far.
    pub images: u64,
    /// Detections published so far.
    pub detections: u64,
    /// Sightings missed so far (a simulated camera's miss rate; 0 for a real one).
    pub missed: u64,
    /// The camera, an index into `[[cameras]]`.
    pub camera: u16,
    /// The conveyor it sees, an index into `[[conveyors]]`.
    pub conveyor: u16,
    /// 1: a simulated camera (delta-camera-sim), which a lockstep planner waits for; 0: a real one.
    pub simulated: u8,
    pub reserved: [u8; 3],
}

impl CameraStatus {
    pub const NAME: &'static str = "CameraStatus";

    pub fn validate(&self) -> Result<(), ValidationError> {
        self.header.validate(Self::NAME)?;
        if self.simulated > 1 {
            return Err(ValidationError::UnknownCode {
                sample: Self::NAME,
                field: "simulated",
                code: u32::from(self.simulated),
            });
        }
        Ok(())
    }
}
