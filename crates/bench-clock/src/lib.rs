//! A criterion [`Measurement`] of the whole process's CPU time.
//!
//! The machines benchmarks run on are shared with other builds: wall time
//! there measures the neighbours as much as the code. Run on a one-thread
//! pool and timed by the process's CPU clock, a benchmark gives seconds of
//! one core, which a neighbour's load hardly moves. Values are nanoseconds,
//! formatted like wall time.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use cpu_time::ProcessTime;

/// Process CPU time (user + system of every thread), as criterion measures it.
pub struct CpuTime;

impl Measurement for CpuTime {
    type Intermediate = ProcessTime;
    type Value = u64;
    fn start(&self) -> ProcessTime {
        ProcessTime::now()
    }
    fn end(&self, i: ProcessTime) -> u64 {
        i.elapsed().as_nanos() as u64
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        static WALL: WallTime = WallTime;
        WALL.formatter()
    }
}

/// Whether `SWEEP_BENCH_CLOCK=cpu` asks for the CPU clock.
pub fn cpu_clock_requested() -> bool {
    std::env::var("SWEEP_BENCH_CLOCK").is_ok_and(|v| v == "cpu")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_advances_with_work_and_not_with_sleep() {
        let c = CpuTime;
        let t = c.start();
        std::thread::sleep(std::time::Duration::from_millis(30));
        let slept = c.end(t);
        let t = c.start();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(x);
        let worked = c.end(t);
        assert!(worked > 1_000_000, "20 M multiply-adds took {worked} ns of CPU");
        assert!(slept < 25_000_000, "a 30 ms sleep cost {slept} ns of CPU");
    }
}
