//! `somnav-khepera-emu`: a Khepera II on a real pseudo-terminal. It prints the device path
//! (and keeps a symlink to it with `--link`), then answers the serial protocol as the robot
//! would, driving in a world file, with configurable delays and faults.

use anyhow::Context;
use clap::Parser;
use rand::{RngExt, SeedableRng};
use serialport::{SerialPort, TTYPort};
use somnav_khepera::{Calibration, Framed, Lines};
use somnav_khepera_emu::robot::{Controller, EmuRobot};
use somnav_khepera_emu::{BANNER, answer};
use somnav_world::World;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(version, about = "Emulate a Khepera II on a pseudo-terminal")]
struct Args {
    /// The world the robot drives in.
    #[arg(long, default_value = "config/worlds/world1.toml")]
    world: PathBuf,
    /// Where the robot stands at the start, `X,Y,HEADING_DEG` (cm, cm, degrees), instead of
    /// the world's `[start]`: a fleet's robot at its `[[fleet]]` table's `start`.
    #[arg(long, value_name = "X,Y,HEADING_DEG")]
    start: Option<String>,
    /// Also make this symlink to the device (a stable name, as /dev/ttyUSB0 would be).
    #[arg(long)]
    link: Option<PathBuf>,
    /// Seed of the sensor noise and the faults.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Amplitude of the uniform noise on each proximity reading, 0 to 1023 (the readings'
    /// range).
    #[arg(long, default_value_t = 5.0)]
    noise: f64,
    /// Delay before each reply, ms (at most 10 000: a robot that slow is gone).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=10_000))]
    delay_ms: u64,
    /// Probability that a reply is not sent.
    #[arg(long, default_value_t = 0.0)]
    drop: f64,
    /// Probability that garbage bytes are sent instead of a reply.
    #[arg(long, default_value_t = 0.0)]
    garbage: f64,
    /// Run the robot's clock this many times faster than the wall clock (quick tests: the
    /// wheels reach their targets sooner, the protocol is the same).
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Unplug the robot this many ms after the start: the device goes away (and the
    /// symlink), the robot keeps its pose and its wheels their last speed.
    #[arg(long)]
    unplug_after_ms: Option<u64>,
    /// ... and plug it in again, on a new device, after this many ms.
    #[arg(long, default_value_t = 2000)]
    unplug_for_ms: u64,
    /// Print every command line received (to stdout, after the device line).
    #[arg(long)]
    trace: bool,
    /// The position controller stops up to this many pulses short of its target, as a real
    /// controller with a deadband does (0: on the exact pulse).
    #[arg(long, default_value_t = Controller::default().deadband)]
    deadband: f64,
    /// Acceleration ramp: ms from standing to the position speed (0: at once).
    #[arg(long, default_value_t = Controller::default().ramp_ms)]
    ramp_ms: f64,
    /// Wheel speed of position moves (`C`), pulses per 10 ms.
    #[arg(long, default_value_t = Controller::default().position_speed)]
    position_speed: f64,
    /// After a position move stops, the counters creep on this many pulses (0: none).
    #[arg(long, default_value_t = Controller::default().creep_pulses)]
    creep_pulses: f64,
    /// The graph's rate, steps per second: the world's movers (their speeds are cm per step)
    /// move this many steps per second of the robot's time.
    #[arg(long, default_value_t = somnav_khepera_emu::robot::STEP_RATE_HZ)]
    rate_hz: f64,
    /// Refuse `K` (the controller's status), as a firmware without it does.
    #[arg(long)]
    no_status: bool,
    /// The ideal controller: `--deadband 0 --ramp-ms 0 --creep-pulses 0`.
    #[arg(long, conflicts_with_all = ["deadband", "ramp_ms", "creep_pulses"])]
    exact: bool,
}

impl Args {
    /// The controller the flags describe, checked.
    fn controller(&self) -> anyhow::Result<Controller> {
        let c = if self.exact {
            Controller::EXACT
        } else {
            Controller {
                deadband: self.deadband,
                ramp_ms: self.ramp_ms,
                position_speed: self.position_speed,
                creep_pulses: self.creep_pulses,
                status: true,
            }
        };
        for (name, v, max) in [
            ("--deadband", c.deadband, 50.0),
            ("--ramp-ms", c.ramp_ms, 2000.0),
            ("--creep-pulses", c.creep_pulses, 50.0),
        ] {
            anyhow::ensure!((0.0..=max).contains(&v), "{name} {v}: 0-{max}");
        }
        anyhow::ensure!(
            (1.0..=127.0).contains(&c.position_speed),
            "--position-speed {}: 1-127 pulses per 10 ms",
            c.position_speed
        );
        Ok(Controller {
            status: !self.no_status,
            ..c
        })
    }
}

/// The robot's end of the serial line: a pseudo-terminal pair (the slave kept open too, so
/// the master never reads EIO between two users of the port).
struct Port {
    master: TTYPort,
    _slave: TTYPort,
}

impl Port {
    /// A new device, announced on stdout and behind the symlink `link`, with the banner sent.
    fn plug_in(link: Option<&PathBuf>) -> anyhow::Result<Port> {
        let (mut master, slave) = TTYPort::pair().context("cannot open a pseudo-terminal")?;
        let device = slave.name().context("the pseudo-terminal has no name")?;
        if let Some(link) = link {
            remove_link(link);
            std::os::unix::fs::symlink(&device, link)
                .with_context(|| format!("cannot make the symlink {}", link.display()))?;
        }
        say(&format!("khepera-emu: device {device}"));
        master.set_timeout(Duration::from_millis(5))?;
        master.write_all(BANNER.as_bytes())?;
        Ok(Port {
            master,
            _slave: slave,
        })
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    for (name, p) in [("--drop", args.drop), ("--garbage", args.garbage)] {
        anyhow::ensure!((0.0..=1.0).contains(&p), "{name} {p}: a probability is 0-1");
    }
    anyhow::ensure!(
        args.speedup > 0.0 && args.speedup <= 100.0,
        "--speedup {}: 0-100",
        args.speedup
    );
    anyhow::ensure!(
        (0.0..=1023.0).contains(&args.noise),
        "--noise {}: 0-1023 (a reading's range)",
        args.noise
    );
    anyhow::ensure!(
        args.rate_hz.is_finite() && args.rate_hz > 0.0,
        "--rate-hz {}: give the graph's steps per second, a number > 0",
        args.rate_hz
    );
    if let Some(link) = &args.link {
        check_link(link)?;
    }
    let controller = args.controller()?;
    let mut world = World::load(&args.world)?;
    if let Some(s) = &args.start {
        world.start = start_at(s, &world)?;
    }
    let mut robot = EmuRobot::new(
        world,
        Calibration::default(),
        controller,
        args.noise,
        args.seed,
    )
    .stepping_at(args.rate_hz);
    // SIGINT/SIGTERM end the loop, so the symlink goes with the emulator.
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = stop.clone();
    ctrlc::set_handler(move || on_signal.store(true, Ordering::SeqCst))
        .context("cannot install the signal handler")?;
    let mut faults = rand_pcg::Pcg64::seed_from_u64(args.seed ^ 0x5eed);
    let _remove_link = RemoveLink(args.link.clone());
    let mut port = Port::plug_in(args.link.as_ref())?;
    let started = Instant::now();
    let mut unplug = args.unplug_after_ms.map(Duration::from_millis);
    let mut lines = Lines::default();
    let mut buf = [0u8; 256];
    let mut last = Instant::now();
    let mut looked = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        if looked.elapsed() >= Duration::from_millis(100) {
            looked = Instant::now();
            if output_gone() {
                break;
            }
        }
        if unplug.is_some_and(|t| started.elapsed() >= t) {
            unplug = None;
            drop(port);
            if let Some(link) = &args.link {
                remove_link(link);
            }
            say(&format!(
                "khepera-emu: unplugged for {} ms, wheels at {:?}",
                args.unplug_for_ms,
                robot.current_speeds()
            ));
            // The robot goes on with what it was last told, as a real one would.
            let gone = Instant::now();
            let mut still = Duration::ZERO;
            while gone.elapsed() < Duration::from_millis(args.unplug_for_ms) {
                std::thread::sleep(Duration::from_millis(5));
                let now = Instant::now();
                let before = robot.counters();
                robot.advance(now.duration_since(last).as_secs_f64() * args.speedup);
                // Still: the wheels did not turn (done, stopped, or blocked by a wall).
                if robot.counters() == before {
                    still += now.duration_since(last);
                }
                last = now;
            }
            say(&format!(
                "khepera-emu: plugged in again; the wheels stood still for {} ms of the outage",
                still.as_millis()
            ));
            lines.clear();
            port = Port::plug_in(args.link.as_ref())?;
        }
        let master = &mut port.master;
        match master.read(&mut buf) {
            Ok(n) => lines.push(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                ) => {}
            Err(e) => return Err(e).context("the pseudo-terminal failed"),
        }
        let now = Instant::now();
        robot.advance(now.duration_since(last).as_secs_f64() * args.speedup);
        last = now;
        while let Some(f) = lines.next_framed() {
            let Framed::Line(line) = f else {
                master.write_all(somnav_khepera::protocol::refusal().as_bytes())?;
                continue;
            };
            if args.trace {
                say(&format!("khepera-emu: got {line}"));
            }
            let reply = answer(&mut robot, &line);
            if args.delay_ms > 0 {
                std::thread::sleep(Duration::from_millis(args.delay_ms));
            }
            if faults.random::<f64>() < args.drop {
                continue;
            }
            if faults.random::<f64>() < args.garbage {
                let junk: Vec<u8> = (0..faults.random_range(1..40))
                    .map(|_| faults.random())
                    .collect();
                master.write_all(&junk)?;
                master.write_all(b"\r\n")?;
                continue;
            }
            master.write_all(reply.as_bytes())?;
        }
    }
    Ok(())
}

/// Removes the `--link` symlink when the emulator ends, however it ends (a signal, an error):
/// a stale link would send the next driver to a device that is gone.
struct RemoveLink(Option<PathBuf>);

impl Drop for RemoveLink {
    fn drop(&mut self) {
        if let Some(link) = &self.0 {
            remove_link(link);
        }
    }
}

/// Prints one line of the emulator's events on stdout, flushed; nothing once its reader is
/// gone (the loop sees that and ends: [`output_gone`]).
fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}").and_then(|()| out.flush());
}

/// Removes `link` if it is a symlink (ours, or a stale one a killed emulator left); never a
/// file or a folder, which `--link` refuses at the start.
fn remove_link(link: &std::path::Path) {
    if std::fs::symlink_metadata(link).is_ok_and(|m| m.file_type().is_symlink()) {
        let _ = std::fs::remove_file(link);
    }
}

/// Whether `--link` may be made at `link`: nothing there, or a symlink; an error naming the
/// file or folder there otherwise (it would have been deleted).
fn check_link(link: &std::path::Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(link) {
        Ok(m) if !m.file_type().is_symlink() => anyhow::bail!(
            "--link {}: a {} is there, not a symlink; name another path (the emulator only \
             replaces a symlink)",
            link.display(),
            if m.is_dir() { "folder" } else { "file" }
        ),
        _ => Ok(()),
    }
}

/// Whether stdout is a pipe whose reader is gone (`| head -1` ended): the emulator, which
/// prints its events there, then ends as a Unix tool does.
fn output_gone() -> bool {
    let mut fd = libc::pollfd {
        fd: libc::STDOUT_FILENO,
        events: 0,
        revents: 0,
    };
    // SAFETY: poll reads and writes the one pollfd given, and waits not at all.
    let n = unsafe { libc::poll(&raw mut fd, 1, 0) };
    n == 1 && fd.revents & libc::POLLERR != 0
}

/// The start `X,Y,HEADING_DEG` in `world`: refused, with the fix, unless three numbers put the
/// robot's body clear of every wall inside the arena.
fn start_at(text: &str, world: &World) -> anyhow::Result<somnav_world::StartSpec> {
    let n: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .unwrap_or_default();
    let [x, y, heading_deg] = n[..] else {
        anyhow::bail!("--start {text:?}: give X,Y,HEADING_DEG, three numbers (cm, cm, degrees)");
    };
    let at = somnav_world::geometry::P2::new(x, y);
    anyhow::ensure!(
        n.iter().all(|v| v.is_finite())
            && world.contains(&at)
            && world.clearance(&at) >= somnav_khepera_emu::robot::RADIUS_CM,
        "--start {text:?}: the robot (radius {} cm) is not free there in {}; put it inside the \
         arena, clear of every wall",
        somnav_khepera_emu::robot::RADIUS_CM,
        world.source.display()
    );
    Ok(somnav_world::StartSpec { x, y, heading_deg })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_start_is_three_numbers_clear_of_every_wall() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
        let s = start_at("70, 8, 135", &world).unwrap();
        assert_eq!((s.x, s.y, s.heading_deg), (70.0, 8.0, 135.0));
        for bad in ["70,8", "a,b,c", "70,8,135,1", "NaN,8,0"] {
            let e = start_at(bad, &world).unwrap_err().to_string();
            assert!(e.contains("--start"), "{bad}: {e}");
        }
        // On the outer wall, and outside the arena.
        for bad in ["0,8,0", "-10,8,0"] {
            let e = start_at(bad, &world).unwrap_err().to_string();
            assert!(e.contains("not free there"), "{bad}: {e}");
        }
    }
}
