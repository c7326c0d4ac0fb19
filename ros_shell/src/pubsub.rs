//! Typed publishers and subscriptions, and endpoint creation that survives a busy RustDDS.

use crate::discovery::{prefix_of, GuidPrefix};
use crate::{stats, watchdog};
use anyhow::{anyhow, Result};
use formation_msgs::RosMessage;
use ros2_client::dds::rustdds::GUID;
use ros2_client::{Publisher, Subscription};
use std::cell::RefCell;
use std::rc::Rc;
use std::time::Duration;

/// A typed publisher on one topic.
pub struct Pub<M: RosMessage> {
    pub(crate) inner: Publisher<M>,
    pub topic: String,
}

impl<M: RosMessage> Pub<M> {
    /// Publishes; an error names the topic.
    pub fn publish(&self, msg: M) -> Result<()> {
        stats::count_published(&msg);
        self.inner
            .publish(msg)
            .map_err(|e| anyhow!("publish on {} failed: {e:?}", self.topic))
    }
    pub fn guid(&self) -> GUID {
        self.inner.guid()
    }
}

/// Which subscriptions the last [`Shell::wait`] saw signalled.
#[derive(Debug, Default)]
pub(crate) struct Readiness {
    /// By poll token.
    pub(crate) ready: Vec<bool>,
    /// Drain every subscription, signalled or not (a periodic safety sweep).
    pub(crate) sweep: bool,
}

/// A typed subscription on one topic, registered with its [`Shell`]'s poll.
pub struct Sub<M: RosMessage> {
    pub(crate) inner: Subscription<M>,
    pub topic: String,
    pub(crate) token: usize,
    pub(crate) readiness: Rc<RefCell<Readiness>>,
}

impl<M: RosMessage> Sub<M> {
    /// Every sample that has arrived, oldest first. Call after each [`Shell::wait`] (the
    /// wake-ups are edge-triggered). Only a subscription the poll signalled is read, plus all
    /// of them on a periodic sweep: draining every subscription on every wake-up costs
    /// O(N^2) reads per agent and tick, which dominated the tick time at 32 agents.
    pub fn take_all(&self) -> Result<Vec<M>> {
        Ok(self.take_all_from()?.into_iter().map(|(m, _)| m).collect())
    }

    /// Like [`Sub::take_all`], each sample with the participant (process) that wrote it, so
    /// that a node can tell a second process on the same topic from the one it knows.
    pub fn take_all_from(&self) -> Result<Vec<(M, GuidPrefix)>> {
        {
            let mut r = self.readiness.borrow_mut();
            let signalled = r.ready.get(self.token).copied().unwrap_or(true);
            if !(signalled || r.sweep) {
                return Ok(Vec::new());
            }
            if let Some(x) = r.ready.get_mut(self.token) {
                *x = false;
            }
        }
        self.take_from_unconditionally()
    }

    fn take_from_unconditionally(&self) -> Result<Vec<(M, GuidPrefix)>> {
        let mut out = Vec::new();
        loop {
            match self.inner.take() {
                Ok(Some((m, info))) => {
                    stats::count_received(&m);
                    out.push((m, prefix_of(&GUID::from(info.publisher_gid()))));
                }
                Ok(None) => return Ok(out),
                Err(e) => return Err(anyhow!("receive on {} failed: {e:?}", self.topic)),
            }
        }
    }
    pub fn guid(&self) -> GUID {
        self.inner.guid()
    }
}

/// Creates a DDS endpoint, retrying while RustDDS's event loop is too busy to take it:
/// RustDDS 0.15 hands every new reader and writer to its event loop through a bounded channel
/// (capacity 100, `try_send`), which overflows when a process creates a hundred endpoints while
/// the discovery of 64 other participants floods the loop ("sending on a full channel").
/// Up to ~5 s of back-off; any other error at once.
pub(crate) fn retry_when_busy<T, E: std::fmt::Debug>(
    mut create: impl FnMut() -> std::result::Result<T, E>,
) -> std::result::Result<T, String> {
    let mut delay = Duration::from_millis(2);
    let mut waited = Duration::ZERO;
    loop {
        watchdog::beat();
        match create() {
            Ok(x) => return Ok(x),
            Err(e) => {
                let text = format!("{e:?}");
                if !text.contains("full channel") || waited > Duration::from_secs(5) {
                    return Err(text);
                }
                std::thread::sleep(delay);
                waited += delay;
                delay = (delay * 2).min(Duration::from_millis(200));
            }
        }
    }
}
