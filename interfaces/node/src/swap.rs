//! `somnav swap` as an iceoryx2 request-response: the client asks the graph's launcher for
//! another body, the launcher answers once it has swapped (at which step) or refused (why).

use crate::payload::{BodyKind, CLIENT_SEATS, MAX_NODES, SEATS, SwapReply, SwapRequest};
use crate::port::{IpcError, Node, Svc, err, service_name};
use crate::role::Role;
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    Svc,
    SwapRequest,
    (),
    SwapReply,
    (),
>;

fn service(node: &Node) -> Result<Factory, IpcError> {
    let name = service_name(node.graph(), SwapRequest::TOPIC);
    let sn: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|e| err("invalid service name", &name, e))?;
    node.iceoryx()
        .service_builder(&sn)
        .request_response::<SwapRequest, SwapReply>()
        .max_clients(MAX_NODES + CLIENT_SEATS)
        .max_servers(1)
        .max_nodes(MAX_NODES + SEATS)
        .open_or_create()
        .map_err(|e| err("cannot open service", &name, e))
}

/// The launcher's end: takes swap requests and answers each.
pub struct SwapServer {
    server: Server<Svc, SwapRequest, (), SwapReply, ()>,
}

impl SwapServer {
    /// The one server of the graph's swap service (the launcher's).
    pub fn open(node: &Node) -> Result<SwapServer, IpcError> {
        node.may(SwapRequest::TOPIC, true)?;
        let server = service(node)?
            .server_builder()
            .create()
            .map_err(|e| err("cannot create the server of", SwapRequest::TOPIC, e))?;
        Ok(SwapServer { server })
    }

    /// Answers the next waiting request with `answer(request)`, if there is one.
    pub fn serve_one(
        &self,
        answer: impl FnOnce(&SwapRequest) -> SwapReply,
    ) -> Result<bool, IpcError> {
        let Some(pending) = self.take()? else {
            return Ok(false);
        };
        let reply = answer(&pending.request());
        pending.answer(reply)?;
        Ok(true)
    }

    /// The next waiting request, to be answered later (by another host's launcher).
    pub fn take(&self) -> Result<Option<PendingSwap>, IpcError> {
        Ok(self
            .server
            .receive()
            .map_err(|e| err("cannot receive on", SwapRequest::TOPIC, e))?
            .map(|active| PendingSwap { active }))
    }
}

/// A swap request taken and not yet answered: its client waits.
pub struct PendingSwap {
    active: iceoryx2::active_request::ActiveRequest<Svc, SwapRequest, (), SwapReply, ()>,
}

impl PendingSwap {
    /// What the client asked.
    pub fn request(&self) -> SwapRequest {
        *self.active.payload()
    }

    /// Hands the client its answer.
    pub fn answer(self, reply: SwapReply) -> Result<(), IpcError> {
        self.active
            .send_copy(reply)
            .map_err(|e| err("cannot answer on", SwapRequest::TOPIC, e))
    }
}

/// Asks the launcher of `node`'s graph to put robot `robot` (none: the lone robot) in
/// `body`; waits up to `timeout` for the answer.
pub fn request(
    node: &Node,
    robot: Option<&str>,
    body: BodyKind,
    timeout: Duration,
) -> Result<SwapReply, IpcError> {
    node.may(SwapRequest::TOPIC, false)?;
    debug_assert_eq!(node.role(), Role::CLIENT);
    let svc = service(node)?;
    let t0 = Instant::now();
    while svc.dynamic_config().number_of_servers() == 0 {
        if t0.elapsed() >= Duration::from_secs(3) {
            return Err(IpcError(format!(
                "no launcher of graph '{}' answers swaps (is it running? somnav status)",
                node.graph()
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let client: Client<Svc, SwapRequest, (), SwapReply, ()> = svc
        .client_builder()
        .create()
        .map_err(|e| err("cannot create a client of", SwapRequest::TOPIC, e))?;
    let pending = client
        .send_copy(SwapRequest::new(body, robot, std::process::id()))
        .map_err(|e| err("cannot send on", SwapRequest::TOPIC, e))?;
    while t0.elapsed() < timeout {
        if let Some(r) = pending
            .receive()
            .map_err(|e| err("cannot receive the answer on", SwapRequest::TOPIC, e))?
        {
            return Ok(*r.payload());
        }
        if node.stopping() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Err(IpcError(format!(
        "graph '{}': the launcher did not answer the swap within {} s",
        node.graph(),
        timeout.as_secs()
    )))
}
