#![allow(clippy::indexing_slicing)]
//! A real-time host loop: the controller runs against the simulated plant at a fixed rate
//! (1 kHz by default), the way it would run next to a rig, and the latency of each
//! controller step (observer + DSC, from the measurement to the valve command) is recorded
//! in a preallocated histogram. Prints p50, p99, p99.9, max and the deadline misses.
//!
//! ```text
//! cargo run --release -p pneu_core --example rt_loop -- [--steps N] [--rate HZ] [--free]
//! ```
//! `--free` runs back to back without waiting for the period (no pacing: a quick way to get
//! 10^6 samples); `--spin` paces by busy-waiting the whole period, as a host with an
//! isolated core does (the default sleeps until 80 us before the deadline, then spins,
//! which lets the caches go cold and the OS preempt). `--rt` (Linux) also does what a
//! real-time host does before its loop: locks the memory (`mlockall`), pins the thread to
//! the last CPU and asks for `SCHED_FIFO` priority 80; it prints which of these the OS
//! granted. `--warm` runs one step on a scratch copy of the controller state 20 us before
//! each deadline (result discarded) so that the timed step finds code and data in the
//! caches. The loop itself never allocates.

use pneu_core::*;
use std::time::{Duration, Instant};

/// Histogram of latencies in 5 ns bins up to 200 us, plus an overflow count.
struct Histogram {
    bins: Vec<u64>,
    overflow: u64,
    max_ns: u64,
    count: u64,
}

const BIN_NS: u64 = 5;

impl Histogram {
    fn new() -> Self {
        Self {
            bins: vec![0; 40_000],
            overflow: 0,
            max_ns: 0,
            count: 0,
        }
    }

    #[inline]
    fn add(&mut self, ns: u64) {
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        match self.bins.get_mut((ns / BIN_NS) as usize) {
            Some(b) => *b += 1,
            None => self.overflow += 1,
        }
    }

    fn quantile(&self, q: f64) -> u64 {
        let want = (q * self.count as f64).ceil() as u64;
        let mut seen = 0;
        for (i, b) in self.bins.iter().enumerate() {
            seen += b;
            if seen >= want {
                return (i as u64 + 1) * BIN_NS;
            }
        }
        self.max_ns
    }
}

const USAGE: &str = "usage: rt_loop [--steps N] [--rate HZ] [--free | --spin] [--warm] [--rt]
  --steps N   control steps (default 1000000: 1000 s at 1 kHz)
  --rate HZ   control rate (default 1000)
  --free      back to back, no pacing (the quickest way to many samples)
  --spin      pace by busy-waiting the whole period (one CPU at 100% for the whole run)
  --warm      one discarded step on a scratch state 20 us before each deadline
  --rt        mlockall, pin to the last CPU, SCHED_FIFO 80 (Linux; says what was granted)";

fn main() -> Result<(), PneuError> {
    let mut steps: u64 = 1_000_000;
    let mut rate = 1000.0;
    let mut free = false;
    let mut spin = false;
    let mut rt = false;
    let mut warm = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rt" => rt = true,
            "--warm" => warm = true,
            "--steps" => steps = args.next().and_then(|v| v.parse().ok()).unwrap_or(steps),
            "--rate" => rate = args.next().and_then(|v| v.parse().ok()).unwrap_or(rate),
            "--free" => free = true,
            "--spin" => spin = true,
            "--help" | "-h" => {
                println!("{USAGE}");
                return Ok(());
            }
            _ => {
                eprintln!("{USAGE}");
                std::process::exit(2);
            }
        }
    }
    if rt {
        println!("real-time setup: {}", realtime::setup());
    }
    let dt = 1e-3;
    let params = PlantParams::default();
    let plant = LumpedPlant::new(params, Integrator::default())?;
    let ctrl = Controller::new(params, DscGains::default(), ControllerKind::Dsc, dt)?;
    let mut cs = ctrl.initial_state(2.0e5)?;
    let reference = Reference::sine();
    let mut ps = plant.rest_state(reference.at(0, dt).x)?;
    let mut ctrl_hist = Histogram::new();
    let mut plant_hist = Histogram::new();
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut misses = 0u64;
    let mut worst_error = 0.0f64;
    let mut last_input = ControllerInput {
        x: ps.x,
        p_v: ps.p_l,
        p_a: f64::NAN,
        x_d: reference.at(0, dt).x,
        dx_d: 0.0,
        ddx_d: 0.0,
    };
    // Say what is about to happen and for how long before the loop starts (a paced run of
    // the default 10^6 steps takes 1000 s, and --spin keeps a CPU busy all that time).
    let seconds = steps as f64 / rate;
    if free {
        println!("rt_loop: {steps} steps back to back (--free, no pacing)");
    } else if spin {
        println!(
            "rt_loop --spin: {steps} steps at {rate} Hz, busy-waiting each whole period: \
             one CPU at 100% for {seconds:.1} s (--steps N for a shorter run)"
        );
    } else {
        println!(
            "rt_loop: {steps} steps at {rate} Hz (sleep, then spin the last 60 us of each \
             period): {seconds:.1} s (--steps N for a shorter run)"
        );
    }
    let start = Instant::now();
    for k in 0..steps {
        let deadline = start + period.mul_f64(k as f64);
        if !free {
            // Sleep until shortly before the deadline, then spin for precision.
            let now = Instant::now();
            if !spin && deadline > now + Duration::from_micros(80) {
                std::thread::sleep(deadline - now - Duration::from_micros(60));
            }
            if warm {
                // Cache warming: 20 us before the deadline, one step on a scratch copy of
                // the state with the last input (result discarded), so that the real step
                // finds its code and data in the caches. Costs nothing on the latency path.
                let early = deadline
                    .checked_sub(Duration::from_micros(20))
                    .unwrap_or(deadline);
                while Instant::now() < early {
                    std::hint::spin_loop();
                }
                let mut scratch = cs;
                std::hint::black_box(ctrl.step(&mut scratch, &last_input));
            }
            while Instant::now() < deadline {
                std::hint::spin_loop();
            }
        }
        // The reference repeats every 10 s of control steps (sine period 2 s).
        let r = reference.at((k % 10_000) as usize, dt);
        let m = plant.measure(&mut ps);
        let t0 = Instant::now();
        let input = ControllerInput {
            x: m.x,
            p_v: m.p_v,
            p_a: f64::NAN,
            x_d: r.x,
            dx_d: r.dx,
            ddx_d: r.ddx,
        };
        let u = ctrl.step(&mut cs, &input);
        last_input = input;
        let t1 = Instant::now();
        plant.step(&mut ps, u, dt)?;
        let t2 = Instant::now();
        ctrl_hist.add((t1 - t0).as_nanos() as u64);
        plant_hist.add((t2 - t1).as_nanos() as u64);
        if !free && t1 > deadline + period {
            misses += 1;
        }
        if k >= 5000 {
            worst_error =
                worst_error.max((ps.x - reference.at(((k + 1) % 10_000) as usize, dt).x).abs());
        }
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "rt_loop: {steps} steps at {} ({wall:.1} s wall), controller = observer + DSC",
        if free {
            "free run".to_string()
        } else {
            format!("{rate} Hz")
        }
    );
    for (name, h) in [
        ("controller step", &ctrl_hist),
        ("plant period (simulated rig)", &plant_hist),
    ] {
        println!(
            "  {name:30} p50 {:>6} ns  p99 {:>6} ns  p99.9 {:>6} ns  max {:>8} ns  (>200 us: {})",
            h.quantile(0.5),
            h.quantile(0.99),
            h.quantile(0.999),
            h.max_ns,
            h.overflow
        );
    }
    if !free {
        println!("  deadline misses (command later than one period): {misses}");
    }
    println!(
        "  tracking: max |x - x_d| after 5 s = {:.3} mm",
        worst_error * 1e3
    );
    Ok(())
}

/// The usual real-time host setup, through the C library (no extra crate).
#[cfg(target_os = "linux")]
mod realtime {
    #[repr(C)]
    struct SchedParam {
        sched_priority: i32,
    }
    extern "C" {
        fn mlockall(flags: i32) -> i32;
        fn sched_setscheduler(pid: i32, policy: i32, param: *const SchedParam) -> i32;
        fn sched_setaffinity(pid: i32, size: usize, mask: *const u64) -> i32;
    }
    const MCL_CURRENT: i32 = 1;
    const MCL_FUTURE: i32 = 2;
    const SCHED_FIFO: i32 = 1;

    /// Locks memory, pins to the last CPU, asks for SCHED_FIFO 80; says what worked.
    pub fn setup() -> String {
        let cpu = std::thread::available_parallelism().map_or(1, |n| n.get()) - 1;
        let mask: u64 = 1u64 << cpu.min(63);
        // SAFETY: plain system calls on the calling thread with valid pointers.
        let (lock, pin, fifo) = unsafe {
            (
                mlockall(MCL_CURRENT | MCL_FUTURE),
                sched_setaffinity(0, std::mem::size_of::<u64>(), &mask),
                sched_setscheduler(0, SCHED_FIFO, &SchedParam { sched_priority: 80 }),
            )
        };
        let ok = |r: i32| if r == 0 { "yes" } else { "refused" };
        format!(
            "mlockall {}, pinned to CPU {cpu} {}, SCHED_FIFO 80 {}",
            ok(lock),
            ok(pin),
            ok(fifo)
        )
    }
}

#[cfg(not(target_os = "linux"))]
mod realtime {
    pub fn setup() -> String {
        "not available on this OS (Linux only)".to_string()
    }
}
