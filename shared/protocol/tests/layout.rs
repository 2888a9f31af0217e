//! Pins the memory layout of every sample: size, alignment, every field offset and the iceoryx2
//! type name. A failure here means the wire format changed: if that is deliberate, bump the type
//! name's `/vN` and `PROTOCOL_VERSION`, then update the numbers below.

use std::mem::{align_of, offset_of, size_of};

use delta_protocol::samples::{FaultRecord, JointSetpoint, LoggerChannelStatus, LoggerStatus};
use delta_protocol::{
    BeltRide, CameraStatus, ControllerStatus, DetectedItem, Header, IoStatus, JointState,
    PROTOCOL_VERSION, SETPOINT_CHUNK_LEN, SetpointChunk, TorqueCommand,
};
use iceoryx2::prelude::ZeroCopySend;

macro_rules! pin_layout {
    ($ty:ty, size $size:literal, align $align:literal, name $name:literal, { $($field:ident : $off:literal),+ $(,)? }) => {{
        assert_eq!(size_of::<$ty>(), $size, "size of {}", stringify!($ty));
        assert_eq!(align_of::<$ty>(), $align, "alignment of {}", stringify!($ty));
        $(assert_eq!(offset_of!($ty, $field), $off, "offset of {}::{}", stringify!($ty), stringify!($field));)+
        // SAFETY: `type_name` is unsafe because implementors promise a matching layout across
        // processes; calling it only reads a static string.
        let name = unsafe { <$ty as ZeroCopySend>::type_name() };
        assert_eq!(name, $name, "iceoryx2 type name of {}", stringify!($ty));
    }};
}

#[test]
fn protocol_version_is_pinned() {
    assert_eq!(PROTOCOL_VERSION, 3);
    assert_eq!(SETPOINT_CHUNK_LEN, 32);
}

#[test]
fn header_layout() {
    pin_layout!(Header, size 32, align 8, name "delta::Header/v1", {
        cycle: 0, stamp_ns: 8, epoch: 16, protocol_version: 24, reserved: 28,
    });
}

#[test]
fn fault_record_layout() {
    pin_layout!(FaultRecord, size 32, align 8, name "delta::FaultRecord/v1", {
        cycle: 0, value: 8, limit: 16, code: 24, joint: 26, reserved: 27,
    });
}

#[test]
fn joint_setpoint_layout() {
    pin_layout!(JointSetpoint, size 72, align 8, name "delta::JointSetpoint/v1", {
        q: 0, qdot: 24, qddot: 48,
    });
}

#[test]
fn joint_state_layout() {
    pin_layout!(JointState, size 128, align 8, name "delta::JointState/v2", {
        header: 0, q: 32, qdot: 56, tau_measured: 80, belt_counts: 104, belts: 120, reserved: 124,
    });
}

#[test]
fn torque_command_layout() {
    pin_layout!(TorqueCommand, size 64, align 8, name "delta::TorqueCommand/v1", {
        header: 0, state_epoch: 32, tau: 40,
    });
}

#[test]
fn setpoint_chunk_layout() {
    pin_layout!(SetpointChunk, size 3376, align 8, name "delta::SetpointChunk/v2", {
        header: 0, first_cycle: 32, count: 40, reserved: 44, points: 48, rides: 2352,
    });
}

#[test]
fn belt_ride_layout() {
    pin_layout!(BeltRide, size 32, align 8, name "delta::BeltRide/v1", {
        weight: 0, weight_rate: 8, speed_mps: 16, count: 24, conveyor: 28,
    });
}

#[test]
fn controller_status_layout() {
    pin_layout!(ControllerStatus, size 256, align 8, name "delta::ControllerStatus/v1", {
        header: 0, reference: 32, error: 104, sliding: 128, b0: 152, b1: 160,
        wake_latency_ns: 168, compute_ns: 176, slack_ns: 184, deadline_misses: 192,
        planner_epoch: 200, setpoints_end: 208, fault: 216, consecutive_misses: 248,
        law: 252, mode: 253, planner_verdict: 254, machine_verdict: 255,
    });
}

#[test]
fn io_status_layout() {
    pin_layout!(IoStatus, size 112, align 8, name "delta::IoStatus/v1", {
        header: 0, bus_period_ns: 32, applied_torque_cycle: 40, overruns: 48, bus_errors: 56,
        wake_latency_ns: 64, fault: 72, cycles_without_torque: 104, watchdog: 108, backend: 109,
        clock: 110, drives_enabled: 111,
    });
}

#[test]
fn logger_status_layout() {
    pin_layout!(LoggerChannelStatus, size 40, align 8, name "delta::LoggerChannelStatus/v1", {
        received: 0, last_cycle: 8, missing_cycles: 16, gaps: 24, saturated_drains: 32,
    });
    pin_layout!(LoggerStatus, size 336, align 8, name "delta::LoggerStatus/v2", {
        header: 0, drained_cycle: 32, bytes_written: 40, channels: 48, files: 328, state: 332,
        pace: 333, snapshots: 334,
    });
}

#[test]
fn vision_layouts() {
    pin_layout!(DetectedItem, size 88, align 8, name "delta::DetectedItem/v1", {
        header: 0, id: 32, along_m: 40, across_m: 48, height_m: 56, yaw_rad: 64,
        latched_count: 72, conveyor: 76, camera: 78, has_yaw: 80, reserved: 81,
    });
    pin_layout!(CameraStatus, size 64, align 8, name "delta::CameraStatus/v1", {
        header: 0, images: 32, detections: 40, missed: 48, camera: 56, conveyor: 58,
        simulated: 60, reserved: 61,
    });
}
