//! The LCM handle and its subscriptions.

use std::ffi::{CStr, CString};
use std::os::fd::RawFd;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::NonNull;
use std::time::Duration;

use lcm_codec::{DecodeError, Message};
use lcm_sys as sys;

use crate::error::{Error, Result};

/// One received message, as liblcm hands it to a subscriber.
#[derive(Debug)]
pub struct Received<'a> {
    /// The channel it arrived on.
    pub channel: &'a str,
    /// The raw bytes.
    pub data: &'a [u8],
    /// liblcm's receive time, µs since the epoch (the host's clock).
    pub recv_utime: i64,
}

type Callback = dyn FnMut(&Received<'_>);

/// A subscriber's state. It lives behind a raw pointer made by
/// `Box::into_raw` (handed to C as user data, never moved, and reached only
/// through that pointer), and is freed with `Box::from_raw` after
/// `lcm_unsubscribe`.
struct Slot {
    callback: Box<Callback>,
    channel: String,
    raw: *mut sys::lcm_subscription_t,
    /// A panic caught in the callback, reported by the next `handle`.
    panicked: Option<String>,
}

/// Identifies a subscription, to unsubscribe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubscriptionId(usize);

/// A channel name ready for C, made once so that publishing does not
/// allocate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    name: String,
    c: CString,
}

impl Channel {
    /// Make a channel name (no NUL bytes).
    pub fn new(name: &str) -> Result<Self> {
        Ok(Self {
            name: name.to_string(),
            c: CString::new(name).map_err(|_| Error::Nul(name.to_string()))?,
        })
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// An LCM instance: owns the `lcm_t` and every subscription made on it.
pub struct Lcm {
    raw: NonNull<sys::lcm_t>,
    /// Each from `Box::into_raw`; `None` once unsubscribed.
    slots: Vec<Option<NonNull<Slot>>>,
}

// `Lcm` is neither `Send` nor `Sync`: its callbacks need not be `Send`
// (they may hold an `Rc`), and they run on the thread that calls `handle`.
// Make the handle on the thread that uses it.

impl std::fmt::Debug for Lcm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lcm")
            .field("subscriptions", &self.slots.iter().flatten().count())
            .finish()
    }
}

/// The default queue capacity of a subscription. liblcm's own default of
/// 30 messages loses messages when a log is replayed at full speed.
pub const DEFAULT_QUEUE: usize = 10_000;

extern "C" fn trampoline(
    rbuf: *const sys::lcm_recv_buf_t,
    channel: *const std::os::raw::c_char,
    user: *mut std::os::raw::c_void,
) {
    // SAFETY: `user` is the `Slot` registered with this subscription (from
    // `Box::into_raw`); it stays allocated until `lcm_unsubscribe` returns,
    // and liblcm calls this only from `lcm_handle`, on the thread that holds
    // `&mut Lcm`, while nothing else touches the slot.
    let slot = unsafe { &mut *(user as *mut Slot) };
    // SAFETY: liblcm passes a valid receive buffer and a NUL-terminated
    // channel name, both valid for the duration of this call.
    let (rbuf, channel) = unsafe { (&*rbuf, CStr::from_ptr(channel)) };
    let data = if rbuf.data.is_null() || rbuf.data_size == 0 {
        &[][..]
    } else {
        // SAFETY: `data` points to `data_size` bytes owned by liblcm for
        // the duration of the callback.
        unsafe { std::slice::from_raw_parts(rbuf.data as *const u8, rbuf.data_size as usize) }
    };
    let recv = Received {
        channel: channel.to_str().unwrap_or(""),
        data,
        recv_utime: rbuf.recv_utime,
    };
    // A panic must not unwind into C: catch it and report it from `handle`.
    let cb = &mut slot.callback;
    if let Err(p) = catch_unwind(AssertUnwindSafe(|| cb(&recv))) {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        slot.panicked.get_or_insert(msg);
    }
}

impl Lcm {
    /// Connect to `url`, or to liblcm's default (`$LCM_DEFAULT_URL`, else
    /// `udpm://239.255.76.67:7667?ttl=0`) when `None`.
    pub fn new(url: Option<&str>) -> Result<Self> {
        let c = url
            .map(|u| CString::new(u).map_err(|_| Error::Nul(u.to_string())))
            .transpose()?;
        let ptr = c.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
        // SAFETY: `ptr` is NULL or a NUL-terminated string alive for the call.
        let raw = unsafe { sys::lcm_create(ptr) };
        let raw = NonNull::new(raw).ok_or_else(|| Error::Create {
            url: url.map_or_else(
                || std::env::var("LCM_DEFAULT_URL").unwrap_or_else(|_| "(default)".into()),
                str::to_string,
            ),
        })?;
        Ok(Self {
            raw,
            slots: Vec::new(),
        })
    }

    /// Publish raw bytes. Does not allocate.
    pub fn publish(&self, channel: &Channel, data: &[u8]) -> Result<()> {
        let n = u32::try_from(data.len()).map_err(|_| Error::TooLarge(data.len()))?;
        // SAFETY: the handle is alive, the channel is NUL-terminated, and
        // `data` is valid for `n` bytes; liblcm copies it before returning.
        let rc = unsafe {
            sys::lcm_publish(
                self.raw.as_ptr(),
                channel.c.as_ptr(),
                data.as_ptr().cast(),
                n,
            )
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(Error::Publish(channel.name.clone()))
        }
    }

    /// Encode and publish a message (allocates the encoding).
    pub fn publish_message<M: Message>(&self, channel: &Channel, msg: &M) -> Result<()> {
        self.publish(channel, &msg.encode()?)
    }

    /// Encode a message into `buf` and publish it: no allocation.
    pub fn publish_into<M: Message>(
        &self,
        channel: &Channel,
        msg: &M,
        buf: &mut [u8],
    ) -> Result<()> {
        let n = msg.encode_into(buf)?;
        self.publish(channel, &buf[..n])
    }

    /// Subscribe to `channel` (a regular expression, as in liblcm) with raw
    /// bytes, and a receive queue of `queue` messages.
    pub fn subscribe_raw<F>(
        &mut self,
        channel: &str,
        queue: usize,
        callback: F,
    ) -> Result<SubscriptionId>
    where
        F: FnMut(&Received<'_>) + 'static,
    {
        let c = CString::new(channel).map_err(|_| Error::Nul(channel.to_string()))?;
        let slot = Box::into_raw(Box::new(Slot {
            callback: Box::new(callback),
            channel: channel.to_string(),
            raw: std::ptr::null_mut(),
            panicked: None,
        }));
        // SAFETY: `Box::into_raw` never returns null.
        let slot = unsafe { NonNull::new_unchecked(slot) };
        // SAFETY: the handle is alive; `slot` stays allocated until this
        // struct unsubscribes and frees it.
        let raw = unsafe {
            sys::lcm_subscribe(
                self.raw.as_ptr(),
                c.as_ptr(),
                Some(trampoline),
                slot.as_ptr().cast(),
            )
        };
        if raw.is_null() {
            // SAFETY: liblcm did not keep the pointer; it is ours alone.
            drop(unsafe { Box::from_raw(slot.as_ptr()) });
            return Err(Error::Subscribe(channel.to_string()));
        }
        // SAFETY: no callback can run before `lcm_handle`, which needs
        // `&mut self`: this is the only access to the slot now.
        unsafe { (*slot.as_ptr()).raw = raw };
        let cap = i32::try_from(queue).unwrap_or(i32::MAX);
        // SAFETY: `raw` is the live subscription just made.
        if unsafe { sys::lcm_subscription_set_queue_capacity(raw, cap) } != 0 {
            // SAFETY: as above; undo the subscription, after which liblcm
            // no longer refers to the slot, and free it.
            unsafe {
                sys::lcm_unsubscribe(self.raw.as_ptr(), raw);
                drop(Box::from_raw(slot.as_ptr()));
            }
            return Err(Error::QueueCapacity(channel.to_string()));
        }
        self.slots.push(Some(slot));
        Ok(SubscriptionId(self.slots.len() - 1))
    }

    /// Subscribe to `channel` with a decoded message type. Messages that do
    /// not decode (wrong fingerprint, truncated, ...) reach the callback as
    /// the error, so that the caller can count and report them.
    pub fn subscribe<M, F>(
        &mut self,
        channel: &str,
        queue: usize,
        mut callback: F,
    ) -> Result<SubscriptionId>
    where
        M: Message,
        F: FnMut(&Received<'_>, std::result::Result<M, DecodeError>) + 'static,
    {
        self.subscribe_raw(channel, queue, move |r| callback(r, M::decode(r.data)))
    }

    /// Remove a subscription.
    pub fn unsubscribe(&mut self, id: SubscriptionId) -> Result<()> {
        if let Some(slot) = self.slots.get_mut(id.0).and_then(Option::take) {
            // SAFETY: the slot's `raw` is a live subscription of this handle;
            // after `lcm_unsubscribe` liblcm no longer refers to the slot,
            // which is freed here, once.
            unsafe {
                sys::lcm_unsubscribe(self.raw.as_ptr(), (*slot.as_ptr()).raw);
                drop(Box::from_raw(slot.as_ptr()));
            }
        }
        Ok(())
    }

    fn take_panic(&mut self) -> Result<()> {
        for slot in self.slots.iter().flatten() {
            // SAFETY: no callback runs now (`&mut self`, outside
            // `lcm_handle`), so this is the only access to the slot.
            let slot = unsafe { &mut *slot.as_ptr() };
            if let Some(message) = slot.panicked.take() {
                return Err(Error::CallbackPanicked {
                    channel: slot.channel.clone(),
                    message,
                });
            }
        }
        Ok(())
    }

    /// Wait for and dispatch one message.
    pub fn handle(&mut self) -> Result<()> {
        // SAFETY: the handle is alive; callbacks run on this thread.
        let rc = unsafe { sys::lcm_handle(self.raw.as_ptr()) };
        self.take_panic()?;
        if rc == 0 {
            Ok(())
        } else {
            Err(Error::Handle)
        }
    }

    /// Dispatch one message if one arrives within `timeout`. Returns whether
    /// one was handled.
    pub fn handle_timeout(&mut self, timeout: Duration) -> Result<bool> {
        let ms = i32::try_from(timeout.as_millis()).unwrap_or(i32::MAX);
        // SAFETY: as in `handle`.
        let rc = unsafe { sys::lcm_handle_timeout(self.raw.as_ptr(), ms) };
        self.take_panic()?;
        match rc {
            0 => Ok(false),
            r if r > 0 => Ok(true),
            _ => Err(Error::Handle),
        }
    }

    /// The file descriptor that becomes readable when a message is waiting
    /// (for `poll`); then [`Lcm::handle`] will not block.
    pub fn fileno(&self) -> RawFd {
        // SAFETY: the handle is alive.
        unsafe { sys::lcm_get_fileno(self.raw.as_ptr()) }
    }
}

impl Drop for Lcm {
    fn drop(&mut self) {
        for slot in self.slots.iter_mut().filter_map(Option::take) {
            // SAFETY: a live subscription of this live handle; once it is
            // gone liblcm no longer refers to the slot, which is freed once.
            unsafe {
                sys::lcm_unsubscribe(self.raw.as_ptr(), (*slot.as_ptr()).raw);
                drop(Box::from_raw(slot.as_ptr()));
            }
        }
        // SAFETY: the handle is alive and nothing refers to it after this.
        unsafe { sys::lcm_destroy(self.raw.as_ptr()) };
    }
}
