//! Whether a round uses the world's thread pool, chosen by measuring the rounds.
//!
//! On a quiet machine a model of a few thousand atoms runs 1.5-1.8x faster on two threads than
//! on one. On a busy one (another process wanting a core) a round on two threads waits at its end
//! for the thread that lost its core, up to a whole time slice; measured on the 2-core machine
//! with a busy loop beside it, ms a round on one / two threads: block-1000 0.025 / 0.042,
//! fluid-10648 0.41 / 0.57 (docs/performance.md, "Threads"). No thread count fixed by size is
//! right in both cases. So a world whose thread count was not given ([`crate::World::new`] with
//! `None`) times its rounds and runs them on the pool or on the calling thread alone, whichever
//! is faster now. Results are the same bits either way (every sum runs in an order fixed by the
//! model), so the choice changes only the time.
//!
//! The policy: the rounds run in the chosen mode and update a running mean of its time. After
//! `gap` such rounds three rounds run in the other mode (a probe), and the mean of the last two
//! is its time: the first may wake the pool's sleeping threads (tens of microseconds, longer than
//! a round of a thousand atoms), which would bias every probe against the pool, and one round
//! alone is too noisy on a shared machine. A probe faster than
//! [`SWITCH`] times the running mean switches modes and the gap starts again at [`FIRST_GAP`];
//! otherwise the gap doubles, up to [`LAST_GAP`], so that on a steady machine the probes cost
//! about 1% (a probe of a mode 1.8x slower every 256 rounds). Rounds that rebuilt the neighbour
//! list (a few times the cost of the others) are not measured: a probe takes one round more for
//! each timed round that rebuilt.

/// Rounds measured before the first probe, and after a switch.
pub const FIRST_GAP: u32 = 16;
/// The longest wait between probes, in measured rounds.
pub const LAST_GAP: u32 = 256;
/// A probe switches modes if it took less than this fraction of the running mean.
pub const SWITCH: f64 = 0.9;
/// Weight of a new round in the running mean.
const WEIGHT: f64 = 0.25;
/// Rounds a probe times in the other mode, after one that is not timed.
const PROBE: u32 = 2;

/// The state of the choice between the pool and the calling thread.
#[derive(Debug, Clone)]
pub struct PoolChoice {
    /// Measure and choose; if false every round uses the pool (if there is one).
    on: bool,
    /// The chosen mode: the calling thread alone.
    serial: bool,
    /// The round now running is a probe of the other mode; the rounds it has still to time (all
    /// of them while the first, untimed, runs), and the sum of those it timed.
    probing: bool,
    warm: bool,
    probe_left: u32,
    probe_sum: f64,
    /// Seconds a round, by mode (`[pool, serial]`): the running mean of the chosen mode, the
    /// last probe of the other; NaN until measured.
    est: [f64; 2],
    /// Rounds measured since the last probe, and how many before the next.
    since: u32,
    gap: u32,
    /// Rounds that ran on the calling thread alone (by choice or probe).
    serial_rounds: u64,
    /// For tests: the modes take turns, round by round, whatever the times.
    alternate: bool,
}

impl PoolChoice {
    /// A choice that measures (`on`) or always takes the pool.
    pub fn new(on: bool) -> PoolChoice {
        PoolChoice {
            on,
            serial: false,
            probing: false,
            warm: false,
            probe_left: 0,
            probe_sum: 0.0,
            est: [f64::NAN; 2],
            since: 0,
            gap: FIRST_GAP,
            serial_rounds: 0,
            alternate: false,
        }
    }

    /// For tests: a choice whose modes take turns round by round (serial first).
    pub fn alternating() -> PoolChoice {
        PoolChoice {
            alternate: true,
            ..PoolChoice::new(true)
        }
    }

    /// Does the next round run on the calling thread alone?
    pub fn next_serial(&mut self) -> bool {
        if !self.on {
            return false;
        }
        if self.alternate {
            self.serial = !self.serial;
            self.serial_rounds += self.serial as u64;
            return self.serial;
        }
        if !self.probing && self.since >= self.gap && !self.est[self.serial as usize].is_nan() {
            (self.probing, self.warm, self.probe_left, self.probe_sum) = (true, false, PROBE, 0.0);
        }
        let serial = self.serial ^ self.probing;
        self.serial_rounds += serial as u64;
        serial
    }

    /// The round just run (in the mode `next_serial` gave) took `secs`; `rebuilt`: it rebuilt the
    /// neighbour list (then it is not measured).
    pub fn record(&mut self, secs: f64, rebuilt: bool) {
        if !self.on || self.alternate {
            return;
        }
        let used = (self.serial ^ self.probing) as usize;
        if self.probing && !self.warm {
            // The untimed first round of a probe, whatever it did.
            self.warm = true;
            return;
        }
        if rebuilt || !secs.is_finite() {
            return;
        }
        if self.probing {
            self.probe_sum += secs;
            self.probe_left -= 1;
            if self.probe_left > 0 {
                return;
            }
            let secs = self.probe_sum / PROBE as f64;
            self.est[used] = secs;
            self.since = 0;
            if secs < SWITCH * self.est[1 - used] {
                self.serial = used == 1;
                self.gap = FIRST_GAP;
            } else {
                self.gap = (self.gap * 2).min(LAST_GAP);
            }
            self.probing = false;
        } else {
            let e = &mut self.est[used];
            *e = if e.is_nan() {
                secs
            } else {
                *e + WEIGHT * (secs - *e)
            };
            self.since += 1;
        }
    }

    /// Does it measure and choose?
    pub fn is_on(&self) -> bool {
        self.on
    }

    /// Rounds run on the calling thread alone so far.
    pub fn serial_rounds(&self) -> u64 {
        self.serial_rounds
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Run `n` rounds whose time is `t(serial)`; how many ran serially.
    fn run(c: &mut PoolChoice, n: usize, t: impl Fn(bool) -> f64) -> usize {
        let mut k = 0;
        for _ in 0..n {
            let s = c.next_serial();
            k += s as usize;
            c.record(t(s), false);
        }
        k
    }

    #[test]
    fn the_pool_stays_while_it_is_faster_and_the_probes_thin_out() {
        let mut c = PoolChoice::new(true);
        let serial = run(&mut c, 2000, |s| if s { 1.8e-4 } else { 1e-4 });
        // Probes of three rounds after 16, 32, 64, 128, 256, 256, ... measured rounds: ten in
        // 2000 (the first four end at round 252, the next six at 1806).
        assert_eq!(serial, 3 * 10);
        assert!(!c.serial);
        assert_eq!(c.gap, LAST_GAP);
    }

    #[test]
    fn a_busy_machine_moves_the_rounds_to_one_thread_and_a_quiet_one_back() {
        let mut c = PoolChoice::new(true);
        // Quiet: the pool wins.
        run(&mut c, 100, |s| if s { 2.7e-4 } else { 1.6e-4 });
        assert!(!c.serial);
        // Busy: the pool's rounds take 0.57 ms, one thread 0.41. The first probe after the change
        // (at most LAST_GAP rounds later, here within 64 + 28) switches.
        let before = c.serial_rounds();
        run(&mut c, 200, |s| if s { 4.1e-4 } else { 5.7e-4 });
        assert!(c.serial);
        assert!(c.serial_rounds() - before > 100);
        // Quiet again: a probe of the pool switches back.
        run(&mut c, 100, |s| if s { 2.7e-4 } else { 1.6e-4 });
        assert!(!c.serial);
    }

    #[test]
    fn rounds_that_rebuild_are_not_measured_and_a_probe_waits_for_one_that_does_not() {
        let mut c = PoolChoice::new(true);
        run(&mut c, FIRST_GAP as usize, |_| 1e-4);
        // The probe's first round is not timed (it may wake the pool); of the next, one rebuilds
        // (ten times slower) and is not timed either, so the probe takes a round more.
        for (secs, rebuilt) in [(1e-2, false), (4e-5, false), (1e-3, true)] {
            assert!(c.next_serial());
            c.record(secs, rebuilt);
            assert!(!c.serial);
        }
        assert!(c.next_serial());
        c.record(6e-5, false);
        assert!(c.serial, "a probe twice as fast switches");
        assert_eq!(c.gap, FIRST_GAP);
    }

    #[test]
    fn off_means_the_pool_for_every_round() {
        let mut c = PoolChoice::new(false);
        assert_eq!(run(&mut c, 500, |s| if s { 1e-5 } else { 1e-3 }), 0);
        assert_eq!(c.serial_rounds(), 0);
    }
}
