//! `somnav-motor`: ActionMsg in, WheelCommand out; a stop when actions stop coming
//! (watchdog) and when the process stops.

use serde::Deserialize;
use somnav_interfaces::config::load;
use somnav_interfaces::ipc::{Events, Task, serve};
use somnav_interfaces::payload::{ActionMsg, WheelCommand};
use somnav_interfaces::process::{self, ProcessError};
use somnav_motor::MotorSpec;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    #[serde(default)]
    motor: MotorSpec,
}

struct Motor {
    spec: MotorSpec,
    last: Option<WheelCommand>,
    since: Instant,
    /// The graph's event log (a watchdog stop is a fault worth seeing).
    events: Events,
}

impl Motor {
    /// A stop for the step of the last command (nothing, if none was ever sent or it stopped).
    fn stop(&mut self) -> Option<WheelCommand> {
        let last = self.last.filter(|c| c.stop == 0)?;
        let stop = WheelCommand {
            stop: 1,
            left: 0.0,
            right: 0.0,
            duration_ms: 0,
            ..last
        };
        self.last = Some(stop);
        Some(stop)
    }
}

impl Task for Motor {
    type In = ActionMsg;
    type Out = WheelCommand;

    fn process(&mut self, a: &ActionMsg) -> Option<WheelCommand> {
        let w = self.spec.wheels(a.action());
        let cmd = WheelCommand {
            seq: a.seq,
            source: a.source,
            action: a.action,
            stop: 0,
            left: w.left,
            right: w.right,
            duration_ms: w.duration_ms,
        };
        self.last = Some(cmd);
        self.since = Instant::now();
        Some(cmd)
    }

    fn idle(&mut self) -> Option<WheelCommand> {
        if self.since.elapsed() < Duration::from_millis(self.spec.watchdog_ms) {
            return None;
        }
        let stop = self.stop()?;
        self.events.warn(
            stop.seq,
            &format!(
                "watchdog: no action for {} ms after step {}, wheels stopped",
                self.spec.watchdog_ms, stop.seq
            ),
        );
        Some(stop)
    }

    fn finish(&mut self) -> Option<WheelCommand> {
        self.stop()
    }
}

fn main() -> ExitCode {
    process::run("motor", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.motor
            .validate()
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let idle = Duration::from_millis(keys.motor.watchdog_ms.min(50));
        let mut motor = Motor {
            spec: keys.motor,
            last: None,
            since: Instant::now(),
            events: node.events()?,
        };
        serve(node, &mut motor, idle, args.readers).map_err(ProcessError::from)
    })
}
