//! The ports of a channel: [`Sender`] (publisher plus notifier) and [`Receiver`] (subscriber plus
//! listener, for blocking receives), over a publish-subscribe and an event service of one name.

use super::config::{IpcError, ipc_err};
use crate::realtime::thread_allocations;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::cell::Cell;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// Samples a subscriber can hold before the oldest is overwritten.
const BUFFER: usize = 16;
const MAX_PORTS: usize = 4;

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn services<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<(PubSub<T>, Event), IpcError> {
    let service_name: ServiceName = name.try_into().map_err(ipc_err("invalid service name"))?;
    let pubsub = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PORTS)
        .max_subscribers(MAX_PORTS)
        .subscriber_max_buffer_size(BUFFER)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| IpcError::new(format!("cannot open or create service {name}"), e))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_PORTS)
        .max_listeners(MAX_PORTS)
        .open_or_create()
        .map_err(|e| IpcError::new(format!("cannot open or create event {name}"), e))?;
    Ok((pubsub, event))
}

/// The sending end of a channel: publisher plus notifier.
pub struct Sender<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    subscribers: PubSub<T>,
    /// Heap allocations made inside iceoryx2's send path (0.10's loan allocates a small block).
    allocations: Cell<u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Opens (or creates) channel `name` for sending.
    pub fn open(node: &Node<ipc::Service>, name: &str) -> Result<Self, IpcError> {
        let (pubsub, event) = services::<T>(node, name)?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(ipc_err("cannot create a publisher"))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(ipc_err("cannot create a notifier"))?;
        Ok(Sender {
            publisher,
            notifier,
            subscribers: pubsub,
            allocations: Cell::new(0),
        })
    }

    /// Publishes a copy of `value` and wakes the listeners; never blocks.
    #[inline]
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let before = thread_allocations();
        self.publisher
            .send_copy(value)
            .map_err(ipc_err("send failed"))?;
        self.notifier.notify().map_err(ipc_err("notify failed"))?;
        self.allocations
            .set(self.allocations.get() + thread_allocations() - before);
        Ok(())
    }

    /// Heap allocations the calling thread made inside iceoryx2's send path so far.
    pub fn allocations(&self) -> u64 {
        self.allocations.get()
    }

    /// How many subscribers the channel has now.
    pub fn subscribers(&self) -> usize {
        self.subscribers.dynamic_config().number_of_subscribers()
    }

    /// Connects to subscribers that appeared since the last send.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(ipc_err("update_connections failed"))
    }
}

/// The receiving end of a channel: subscriber plus listener, for blocking receives.
pub struct Receiver<T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    /// The listener's socket, for ppoll.
    fd: i32,
    publishers: PubSub<T>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    /// Opens (or creates) channel `name` for receiving.
    pub fn open(node: &Node<ipc::Service>, name: &str) -> Result<Self, IpcError> {
        let (pubsub, event) = services::<T>(node, name)?;
        let subscriber = pubsub
            .subscriber_builder()
            .create()
            .map_err(ipc_err("cannot create a subscriber"))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(ipc_err("cannot create a listener"))?;
        // SAFETY: the descriptor is only used for ppoll, while the listener that owns it lives.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Receiver {
            subscriber,
            listener,
            fd,
            publishers: pubsub,
        })
    }

    /// The next sample, if one is there.
    #[inline]
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc_err("receive failed"))?
            .map(|s| *s.payload()))
    }

    /// The next sample, waiting at most `timeout` for it.
    ///
    /// The wait is a `ppoll` on the listener's socket, which keeps microsecond deadlines:
    /// iceoryx2's own `timed_wait` sets a socket receive timeout, which the kernel rounds to its
    /// timer tick (milliseconds), too coarse for a 244 µs period.
    #[inline]
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Ok(None);
            }
            // A notify that lands between receive() and the poll leaves the socket readable: not lost.
            // The fd lives as long as the listener.
            if crate::realtime::wait_readable(self.fd, timeout - waited) {
                // Consume the notifications, so the next ppoll blocks again.
                match self.listener.try_wait(|_| {}) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(e) => return Err(IpcError::new("wait failed", e)),
                }
            }
        }
    }

    /// How many publishers the channel has now.
    pub fn publishers(&self) -> usize {
        self.publishers.dynamic_config().number_of_publishers()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::super::housekeeping::{remove_shm_leftovers, shm_files};
    use super::super::messages::{CommandMsg, Header, Kind};
    use super::super::nodes::{clean_dead_nodes, node};
    use super::*;

    #[test]
    fn a_sender_delivers_to_a_receiver_and_an_empty_channel_receives_nothing() {
        let prefix = format!("rths_unit_ports_{}_", std::process::id());
        {
            let n = node("ports-test", &prefix).unwrap();
            let rx: Receiver<CommandMsg> = Receiver::open(&n, "rths/unit").unwrap();
            let tx: Sender<CommandMsg> = Sender::open(&n, "rths/unit").unwrap();
            assert_eq!((tx.subscribers(), rx.publishers()), (1, 1));
            assert_eq!(rx.try_recv().unwrap(), None);
            assert_eq!(rx.recv_timeout(Duration::from_millis(1)).unwrap(), None);
            let sent = CommandMsg {
                header: Header::new(Kind::Data, 5, 77),
                x_c: 1.25,
                ..Default::default()
            };
            tx.update_connections().unwrap();
            tx.send(sent).unwrap();
            assert_eq!(rx.recv_timeout(Duration::from_secs(5)).unwrap(), Some(sent));
            assert_eq!(rx.try_recv().unwrap(), None, "one send, one sample");
        }
        clean_dead_nodes(&prefix).unwrap();
        remove_shm_leftovers(&prefix);
        assert_eq!(shm_files(&prefix), Vec::<std::path::PathBuf>::new());
    }
}
