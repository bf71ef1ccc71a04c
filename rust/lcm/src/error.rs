//! The one error type of this crate.

use thiserror::Error;

/// Everything that can go wrong talking to liblcm.
#[derive(Debug, Error)]
pub enum Error {
    /// `lcm_create` failed (bad URL, no multicast route, ...).
    #[error("cannot create LCM for `{url}` (is there a multicast route? `ip route add 224.0.0.0/4 dev lo`)")]
    Create {
        /// The provider URL tried.
        url: String,
    },
    /// A channel or path contains a NUL byte.
    #[error("`{0}` contains a NUL byte")]
    Nul(String),
    /// A message is too large for liblcm.
    #[error("message of {0} bytes is too large")]
    TooLarge(usize),
    /// `lcm_publish` failed.
    #[error("publish on `{0}` failed")]
    Publish(String),
    /// `lcm_subscribe` failed.
    #[error("subscribe to `{0}` failed")]
    Subscribe(String),
    /// `lcm_subscription_set_queue_capacity` failed.
    #[error("cannot set the queue capacity of `{0}`")]
    QueueCapacity(String),
    /// `lcm_handle` failed.
    #[error("lcm_handle failed")]
    Handle,
    /// A subscriber's callback panicked; the panic was caught at the C
    /// boundary and is reported here.
    #[error("a subscriber on `{channel}` panicked: {message}")]
    CallbackPanicked {
        /// The channel.
        channel: String,
        /// The panic message.
        message: String,
    },
    /// An event log could not be opened.
    #[error("cannot open event log `{0}`")]
    LogOpen(String),
    /// An event could not be written.
    #[error("cannot write to event log")]
    LogWrite,
    /// An encoding error.
    #[error(transparent)]
    Encode(#[from] lcm_codec::EncodeError),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
