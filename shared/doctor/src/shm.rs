//! How much of `/dev/shm` the services of one cell take, from the protocol's payload sizes and
//! quality of service.
//!
//! iceoryx2 0.9.3 gives every publisher one data segment of
//! `max_subscribers × (subscriber_max_buffer_size + subscriber_max_borrowed_samples) +
//! history_size + publisher_max_loaned_samples` samples (`required_amount_of_samples_per_data_segment`),
//! each sample the payload plus iceoryx2's header. Every service also has a dynamic segment (its
//! port lists) and every subscriber a connection queue per publisher; both are small and covered
//! by a fixed allowance per service. The figure is an upper estimate, not an exact count.

use delta_protocol::registry::{SERVICES, ServiceKind};
use delta_protocol::services::PubSubQos;

/// iceoryx2's default `publisher_max_loaned_samples`.
pub const PUBLISHER_MAX_LOANED_SAMPLES: usize = 2;
/// Bytes added to each sample for iceoryx2's header and alignment (an upper estimate).
pub const SAMPLE_OVERHEAD_BYTES: usize = 64;
/// Dynamic segment, connection queues and management files of one service (an upper estimate).
pub const SERVICE_ALLOWANCE_BYTES: u64 = 256 * 1024;

/// One publish-subscribe service of the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceDemand {
    pub name: &'static str,
    pub payload_bytes: usize,
    pub qos: PubSubQos,
}

impl ServiceDemand {
    /// Samples in one publisher's data segment.
    pub fn samples_per_publisher(&self) -> usize {
        self.qos.max_subscribers
            * (self.qos.subscriber_max_buffer_size + self.qos.subscriber_max_borrowed_samples)
            + self.qos.history_size
            + PUBLISHER_MAX_LOANED_SAMPLES
    }

    /// Bytes of all publishers' data segments plus the per-service allowance.
    pub fn bytes(&self) -> u64 {
        let sample = (self.payload_bytes + SAMPLE_OVERHEAD_BYTES).next_multiple_of(8);
        (self.samples_per_publisher() * sample * self.qos.max_publishers) as u64
            + SERVICE_ALLOWANCE_BYTES
    }
}

/// The publish-subscribe services of one cell, as the protocol's registry lists them.
pub fn cell_services() -> Vec<ServiceDemand> {
    SERVICES
        .iter()
        .filter_map(|s| match s.kind {
            ServiceKind::PubSub { payload, qos } => Some(ServiceDemand {
                name: s.leaf,
                payload_bytes: payload.size,
                qos,
            }),
            ServiceKind::Event { .. } => None,
        })
        .collect()
}

/// The event services of one cell (no data segment: only the per-service allowance).
pub fn event_services() -> u64 {
    SERVICES.iter().filter(|s| s.is_event()).count() as u64
}

/// Bytes of `/dev/shm` one running cell takes (upper estimate).
pub fn cell_demand_bytes() -> u64 {
    cell_services()
        .iter()
        .map(ServiceDemand::bytes)
        .sum::<u64>()
        + event_services() * SERVICE_ALLOWANCE_BYTES
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demand_is_megabytes_not_gigabytes() {
        let s = cell_services();
        // io/state: 8 subscribers × (256 + 2) + 1 of history + 2 loans.
        assert_eq!(s[0].samples_per_publisher(), 2067);
        // The setpoint service has room for two planners (hand-over).
        assert_eq!(s[2].qos.max_publishers, 2);
        let total = cell_demand_bytes();
        assert!(total > 2 << 20 && total < 64 << 20, "{total}");
    }

    #[test]
    fn every_service_the_protocol_opens_is_counted() {
        assert_eq!(cell_services().len(), 8, "the publish-subscribe services");
        // io/state_ready, ctrl/torque_ready, plan/setpoints_ready, io/reset and log/snapshot:
        // each has its dynamic segment and management files.
        let pub_sub: u64 = cell_services().iter().map(ServiceDemand::bytes).sum();
        assert_eq!(cell_demand_bytes() - pub_sub, 5 * SERVICE_ALLOWANCE_BYTES);
    }
}
