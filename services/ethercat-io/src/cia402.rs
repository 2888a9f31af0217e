//! CiA 402 (IEC 61800-7-201) power drive state machine: the statusword decoding and the
//! controlword commands both sides use, the MainDevice's sequencer that walks a drive from
//! "switch on disabled" to "operation enabled" (with fault reset), and the drive-side state
//! machine the emulator runs.

// The objects of the cycle are the PDO profiles' (delta-config), defined there once.
pub use delta_config::ethercat_profile::object::{
    CONTROLWORD, ERROR_CODE, MAX_TORQUE, MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY,
    POSITION_ACTUAL, STATUSWORD, TARGET_TORQUE, TORQUE_ACTUAL, VELOCITY_ACTUAL,
};
/// Motor rated torque 0x6076 [mN·m].
pub const MOTOR_RATED_TORQUE: u16 = 0x6076;
/// Mode 10: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;

/// Controlword commands (the bit patterns of the standard's table).
pub mod command {
    /// Shutdown: → ready to switch on.
    pub const SHUTDOWN: u16 = 0x0006;
    /// Switch on: → switched on.
    pub const SWITCH_ON: u16 = 0x0007;
    /// Enable operation: → operation enabled.
    pub const ENABLE_OPERATION: u16 = 0x000F;
    /// Disable voltage: → switch on disabled.
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    /// Quick stop (bit 2 low with voltage enabled): → quick stop active.
    pub const QUICK_STOP: u16 = 0x0002;
    /// Fault reset (rising edge of bit 7).
    pub const FAULT_RESET: u16 = 0x0080;
}

/// The states of the drive state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

/// Statusword bit 4: voltage enabled.
pub const SW_VOLTAGE_ENABLED: u16 = 1 << 4;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 1 << 7;
/// Statusword bit 9: remote (controlword is obeyed).
pub const SW_REMOTE: u16 = 1 << 9;

impl State {
    /// Decodes a statusword (bits 0–3, 5, 6); `None` for a pattern the standard does not define.
    pub fn from_statusword(sw: u16) -> Option<State> {
        Some(match (sw & 0x4F, sw & 0x6F) {
            (0x00, _) => State::NotReadyToSwitchOn,
            (0x40, _) => State::SwitchOnDisabled,
            (_, 0x21) => State::ReadyToSwitchOn,
            (_, 0x23) => State::SwitchedOn,
            (_, 0x27) => State::OperationEnabled,
            (_, 0x07) => State::QuickStopActive,
            (0x0F, _) => State::FaultReactionActive,
            (0x08, _) => State::Fault,
            _ => return None,
        })
    }

    /// The state bits of the statusword (bits 0–3, 5, 6).
    pub fn statusword_bits(self) -> u16 {
        match self {
            State::NotReadyToSwitchOn => 0x00,
            State::SwitchOnDisabled => 0x40,
            State::ReadyToSwitchOn => 0x21,
            State::SwitchedOn => 0x23,
            State::OperationEnabled => 0x27,
            State::QuickStopActive => 0x07,
            State::FaultReactionActive => 0x0F,
            State::Fault => 0x08,
        }
    }

    /// Torque is applied only here.
    pub fn is_enabled(self) -> bool {
        self == State::OperationEnabled
    }

    pub fn is_fault(self) -> bool {
        matches!(self, State::Fault | State::FaultReactionActive)
    }
}

/// What the MainDevice asks of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// Walk to operation enabled (resetting a fault on the way).
    Enable,
    /// Walk to switched on and stay there: power on, no torque, brakes in, one controlword
    /// from operation enabled (waiting for the first torque). A fault is not reset.
    Ready,
    /// Stop: quick stop from operation enabled, then stay out of operation.
    QuickStop,
}

/// The MainDevice's side: the controlword that moves a drive one step towards the goal. Fault
/// reset needs a rising edge of bit 7, so the sequencer alternates 0 and `FAULT_RESET` while the
/// drive stays in fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sequencer {
    last: u16,
}

impl Sequencer {
    pub const fn new() -> Self {
        Self { last: 0 }
    }

    /// The controlword for this cycle, given the drive's decoded state.
    pub fn controlword(&mut self, state: Option<State>, goal: Goal) -> u16 {
        use command::*;
        let cw = match (goal, state) {
            (_, None | Some(State::NotReadyToSwitchOn | State::FaultReactionActive)) => {
                DISABLE_VOLTAGE
            }
            (Goal::QuickStop, Some(State::OperationEnabled | State::QuickStopActive)) => QUICK_STOP,
            (Goal::QuickStop, Some(State::Fault)) => DISABLE_VOLTAGE,
            (Goal::QuickStop, Some(_)) => DISABLE_VOLTAGE,
            (Goal::Ready, Some(State::Fault | State::QuickStopActive)) => DISABLE_VOLTAGE,
            (Goal::Ready, Some(State::SwitchOnDisabled)) => SHUTDOWN,
            (
                Goal::Ready,
                Some(State::ReadyToSwitchOn | State::SwitchedOn | State::OperationEnabled),
            ) => SWITCH_ON,
            (Goal::Enable, Some(State::Fault)) => {
                if self.last & FAULT_RESET != 0 {
                    DISABLE_VOLTAGE
                } else {
                    FAULT_RESET
                }
            }
            (Goal::Enable, Some(State::SwitchOnDisabled)) => SHUTDOWN,
            (Goal::Enable, Some(State::ReadyToSwitchOn)) => SWITCH_ON,
            (Goal::Enable, Some(State::SwitchedOn | State::OperationEnabled)) => ENABLE_OPERATION,
            (Goal::Enable, Some(State::QuickStopActive)) => DISABLE_VOLTAGE,
        };
        self.last = cw;
        cw
    }
}

/// The drive's side of the state machine (what the emulator runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveStateMachine {
    state: State,
    last_controlword: u16,
}

impl Default for DriveStateMachine {
    fn default() -> Self {
        Self::new()
    }
}

impl DriveStateMachine {
    /// Power on: not ready to switch on (the drive leaves it by itself on the first update).
    pub const fn new() -> Self {
        Self {
            state: State::NotReadyToSwitchOn,
            last_controlword: 0,
        }
    }

    pub fn state(&self) -> State {
        self.state
    }

    /// A fault detected by the drive: fault reaction, then fault (entered in one step here).
    pub fn fault(&mut self) {
        self.state = State::Fault;
    }

    /// Applies one controlword (the standard's transitions 1–16; quick stop as with option code
    /// 6 in 0x605A: quick stop active stays until "disable voltage").
    pub fn update(&mut self, cw: u16) -> State {
        let rising_reset = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = cw;
        let disable_voltage = cw & 0x02 == 0;
        let quick_stop = cw & 0x06 == 0x02;
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        use State::*;
        self.state = match self.state {
            NotReadyToSwitchOn => SwitchOnDisabled,
            SwitchOnDisabled if shutdown => ReadyToSwitchOn,
            ReadyToSwitchOn if switch_on || enable => SwitchedOn,
            ReadyToSwitchOn | SwitchedOn if disable_voltage || quick_stop => SwitchOnDisabled,
            SwitchedOn if enable => OperationEnabled,
            SwitchedOn if shutdown => ReadyToSwitchOn,
            OperationEnabled if disable_voltage => SwitchOnDisabled,
            OperationEnabled if quick_stop => QuickStopActive,
            OperationEnabled if shutdown => ReadyToSwitchOn,
            OperationEnabled if switch_on => SwitchedOn,
            QuickStopActive if disable_voltage => SwitchOnDisabled,
            FaultReactionActive => Fault,
            Fault if rising_reset => SwitchOnDisabled,
            s => s,
        };
        self.state
    }

    /// The statusword: state bits, voltage enabled while powered, remote always.
    pub fn statusword(&self) -> u16 {
        let mut sw = self.state.statusword_bits() | SW_REMOTE;
        if matches!(
            self.state,
            State::ReadyToSwitchOn
                | State::SwitchedOn
                | State::OperationEnabled
                | State::QuickStopActive
        ) {
            sw |= SW_VOLTAGE_ENABLED;
        }
        sw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statusword_round_trips_every_state() {
        for s in [
            State::NotReadyToSwitchOn,
            State::SwitchOnDisabled,
            State::ReadyToSwitchOn,
            State::SwitchedOn,
            State::OperationEnabled,
            State::QuickStopActive,
            State::FaultReactionActive,
            State::Fault,
        ] {
            // Other bits (voltage, remote, warning, target reached) do not change the state.
            for extra in [0, SW_VOLTAGE_ENABLED | SW_REMOTE, SW_WARNING | 0x0400] {
                assert_eq!(State::from_statusword(s.statusword_bits() | extra), Some(s));
            }
        }
        assert_eq!(State::from_statusword(0x0001), None);
    }

    #[test]
    fn sequencer_enables_a_drive_from_power_on() {
        let mut drive = DriveStateMachine::new();
        let mut seq = Sequencer::new();
        let mut steps = 0;
        while drive.state() != State::OperationEnabled {
            let cw = seq.controlword(State::from_statusword(drive.statusword()), Goal::Enable);
            drive.update(cw);
            steps += 1;
            assert!(steps < 10, "stuck in {:?}", drive.state());
        }
        // Enabled stays enabled.
        let cw = seq.controlword(Some(drive.state()), Goal::Enable);
        assert_eq!(drive.update(cw), State::OperationEnabled);
    }

    #[test]
    fn fault_reset_needs_a_rising_edge_and_the_sequencer_gives_one() {
        let mut drive = DriveStateMachine::new();
        drive.fault();
        // A held reset bit does not reset.
        drive.update(command::FAULT_RESET);
        drive.fault();
        assert_eq!(drive.update(command::FAULT_RESET), State::Fault);
        assert_eq!(drive.update(0), State::Fault);
        assert_eq!(drive.update(command::FAULT_RESET), State::SwitchOnDisabled);

        let mut drive = DriveStateMachine::new();
        drive.update(0);
        drive.fault();
        let mut seq = Sequencer::new();
        let mut steps = 0;
        while drive.state() != State::OperationEnabled {
            let cw = seq.controlword(State::from_statusword(drive.statusword()), Goal::Enable);
            drive.update(cw);
            steps += 1;
            assert!(steps < 10, "stuck in {:?}", drive.state());
        }
    }

    #[test]
    fn quick_stop_leaves_operation_and_stays_out() {
        let mut drive = DriveStateMachine::new();
        let mut seq = Sequencer::new();
        for _ in 0..6 {
            let cw = seq.controlword(Some(drive.state()), Goal::Enable);
            drive.update(cw);
        }
        assert_eq!(drive.state(), State::OperationEnabled);
        let cw = seq.controlword(Some(drive.state()), Goal::QuickStop);
        assert_eq!(cw, command::QUICK_STOP);
        assert_eq!(drive.update(cw), State::QuickStopActive);
        for _ in 0..5 {
            let cw = seq.controlword(Some(drive.state()), Goal::QuickStop);
            assert!(!drive.update(cw).is_enabled());
        }
        // Re-enabling goes through switch on disabled.
        let cw = seq.controlword(Some(State::QuickStopActive), Goal::Enable);
        assert_eq!(cw, command::DISABLE_VOLTAGE);
        assert_eq!(
            DriveStateMachine {
                state: State::QuickStopActive,
                last_controlword: 2
            }
            .update(cw),
            State::SwitchOnDisabled
        );
    }

    #[test]
    fn ready_waits_in_switched_on_one_controlword_from_operation() {
        let mut drive = DriveStateMachine::new();
        let mut seq = Sequencer::new();
        for _ in 0..6 {
            let cw = seq.controlword(Some(drive.state()), Goal::Ready);
            drive.update(cw);
        }
        assert_eq!(drive.state(), State::SwitchedOn);
        let cw = seq.controlword(Some(drive.state()), Goal::Enable);
        assert_eq!(drive.update(cw), State::OperationEnabled);
        // Back to ready from operation; a fault stays a fault.
        let cw = seq.controlword(Some(drive.state()), Goal::Ready);
        assert_eq!(drive.update(cw), State::SwitchedOn);
        drive.fault();
        for _ in 0..4 {
            let cw = seq.controlword(Some(drive.state()), Goal::Ready);
            assert_eq!(drive.update(cw), State::Fault);
        }
    }

    #[test]
    fn disable_voltage_from_every_powered_state() {
        for s in [
            State::ReadyToSwitchOn,
            State::SwitchedOn,
            State::OperationEnabled,
            State::QuickStopActive,
        ] {
            let mut d = DriveStateMachine {
                state: s,
                last_controlword: 0x0F,
            };
            assert_eq!(d.update(command::DISABLE_VOLTAGE), State::SwitchOnDisabled);
        }
    }
}
