//! A publisher whose next sample is loaned in the slack, so that a publish on the critical path is
//! only the payload write and the `send()`.
//!
//! iceoryx2's `loan_uninit()` takes a chunk from the publisher's pool and first reclaims the
//! chunks its subscribers returned (their completion queues, last written by the other process):
//! in a running cell, loan and send of the torque took 1.8 µs at p50 after a sleep, most of it
//! cache lines coming over from the I/O process's core. Loaning the next chunk right after a
//! send, and writing a placeholder into it, leaves the chunk's lines in this core's cache for the
//! next cycle.

use crate::PortFailure;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{ZeroCopySend, ipc};
use iceoryx2::sample_mut::SampleMut;
use std::fmt::Debug;

/// A publisher with at most one sample loaned ahead.
pub struct LoanAhead<T: Debug + Copy + ZeroCopySend + 'static> {
    next: Option<SampleMut<ipc::Service, T, ()>>,
    publisher: Publisher<ipc::Service, T, ()>,
    /// Written into a sample loaned ahead; never sent: [`LoanAhead::publish`] overwrites it.
    placeholder: T,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> LoanAhead<T> {
    /// Nothing is loaned yet: the first [`LoanAhead::publish`] loans for itself unless
    /// [`LoanAhead::loan_next`] came first.
    pub fn new(publisher: Publisher<ipc::Service, T, ()>, placeholder: T) -> Self {
        Self {
            next: None,
            publisher,
            placeholder,
        }
    }

    /// Loans the sample of the next publish now, unless one is loaned already: called in the
    /// slack, after the cycle's sends.
    pub fn loan_next(&mut self) -> Result<(), PortFailure> {
        if self.next.is_none() {
            let sample = self.publisher.loan_uninit()?;
            self.next = Some(sample.write_payload(self.placeholder));
        }
        Ok(())
    }

    /// Sends `value` in the sample loaned ahead (or in one loaned now): the same delivery as
    /// [`crate::publish`], subscribers that appeared since connected inside the send.
    pub fn publish(&mut self, value: &T) -> Result<(), PortFailure> {
        let mut sample = match self.next.take() {
            Some(sample) => sample,
            None => self
                .publisher
                .loan_uninit()?
                .write_payload(self.placeholder),
        };
        *sample.payload_mut() = *value;
        sample.send()?;
        Ok(())
    }

    /// Whether a sample is loaned ahead.
    pub fn is_loaned(&self) -> bool {
        self.next.is_some()
    }

    pub fn publisher(&self) -> &Publisher<ipc::Service, T, ()> {
        &self.publisher
    }
}
