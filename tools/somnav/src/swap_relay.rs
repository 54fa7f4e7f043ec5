//! `somnav swap` on a graph over several hosts: asked of a launcher whose host does not run
//! the body, the request goes to the launcher of the host that does (the one with the serial
//! port), and its answer comes back to the client. The link between hosts carries
//! publish-subscribe, not request-response, so the asking launcher holds its client's request
//! and relays it as a [`SwapOrder`]; the other answers with a [`SwapAnswer`].

use crate::hosts::HostPart;
use somnav_node::payload::{SwapAnswer, SwapOrder, SwapReply, SwapRequest};
use somnav_node::swap::{PendingSwap, SwapServer};
use somnav_node::{Events, Inbox, IpcError, Node, Outbox, Role};
use std::time::{Duration, Instant};

/// How long a relayed request waits for the body's host to answer: less than the client
/// waits, so it hears why.
pub const ANSWER_WITHIN: Duration = Duration::from_secs(8);

/// One launcher's end of the relay.
pub struct SwapRelay {
    host: String,
    /// Whether this host runs the body: it answers orders; the others relay requests.
    pub runs_body: bool,
    orders_out: Outbox<SwapOrder>,
    orders_in: Inbox<SwapOrder>,
    answers_out: Outbox<SwapAnswer>,
    answers_in: Inbox<SwapAnswer>,
    pending: Option<(PendingSwap, u64, Instant)>,
    sent: u32,
}

impl SwapRelay {
    /// The relay of the launcher of `part` (its ports open on both sides, so the link carries
    /// them from the start).
    pub fn open(node: &Node, part: &HostPart) -> Result<SwapRelay, IpcError> {
        Ok(SwapRelay {
            host: part.name.clone(),
            runs_body: part.runs(Role::BODY),
            orders_out: node.publisher()?,
            orders_in: node.reader(4)?,
            answers_out: node.publisher()?,
            answers_in: node.reader(4)?,
            pending: None,
            sent: 0,
        })
    }

    /// On a host without the body: takes the next request of `swaps` and sends it on, hands
    /// the client the answer once it comes, or refuses it after [`ANSWER_WITHIN`].
    pub fn relay(
        &mut self,
        swaps: &SwapServer,
        step: u64,
        events: &Events,
    ) -> Result<(), IpcError> {
        let now = Instant::now();
        if self.pending.is_none()
            && let Some(p) = swaps.take()?
        {
            let id = u64::from(std::process::id()) << 32 | u64::from(self.sent);
            self.sent += 1;
            self.orders_out
                .send(SwapOrder::new(id, &self.host, p.request()))?;
            events.info(
                step,
                &format!(
                    "swap asked on host '{}' (by pid {}): sent to the host that runs the body",
                    self.host,
                    p.request().from_pid
                ),
            );
            self.pending = Some((p, id, now + ANSWER_WITHIN));
        }
        while let Some(a) = self.answers_in.try_recv()? {
            if self.pending.as_ref().is_some_and(|(_, id, _)| *id == a.id)
                && let Some((p, _, _)) = self.pending.take()
            {
                p.answer(a.reply)?;
            }
        }
        if self.pending.as_ref().is_some_and(|(_, _, by)| now >= *by)
            && let Some((p, _, _)) = self.pending.take()
        {
            let why = format!(
                "swap refused: the host that runs the body did not answer within {} s (is the \
                 link up? somnav status shows it)",
                ANSWER_WITHIN.as_secs()
            );
            events.warn(step, &why);
            p.answer(SwapReply::refused(step, &why))?;
        }
        Ok(())
    }

    /// On the host with the body: answers each order of another host with `answer`.
    pub fn serve(
        &mut self,
        mut answer: impl FnMut(&SwapRequest) -> SwapReply,
    ) -> Result<(), IpcError> {
        while let Some(o) = self.orders_in.try_recv()? {
            // Its own orders come back to it (one process writes and reads the topic).
            if o.from_host() == self.host {
                continue;
            }
            let reply = answer(&o.request);
            self.answers_out.send(SwapAnswer { id: o.id, reply })?;
        }
        Ok(())
    }
}
