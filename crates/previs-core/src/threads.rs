//! Whether a round uses the world's thread pool, chosen by measuring the rounds.
//!
//! On a quiet machine a model of a few thousand atoms runs faster on two threads than on one. On a
//! busy one (another process wanting a core) a round on two threads waits at its end for the thread
//! that lost its core, up to a whole time slice, and can be slower than one thread alone. No thread
//! count fixed by size is right in both cases. So a world whose thread count was not given
//! ([`crate::World::new`] with `None`) times its rounds and runs them on the pool or on the calling
//! thread alone, whichever is faster now. Results are the same bits either way (every sum runs in
//! an order fixed by the model), so the choice changes only the time.
//!
//! The policy compares means over windows long enough to hold several time slices: a pool
//! round's time on a busy machine is fast or stalled by turns of a few milliseconds, and a
//! probe of two or three rounds mostly catches one or the other (and so switches modes back and
//! forth on chance). The rounds run in the chosen mode and their mean is kept. Once they have
//! run [`FIRST_GAP_S`] (and at least [`MIN_ROUNDS`] rounds), the other mode is probed: for the
//! pool, one untimed round first (it may wake the pool's sleeping threads, tens of microseconds,
//! longer than a round of a thousand atoms); then rounds until [`PROBE_S`] and [`MIN_ROUNDS`] are
//! timed, or only until one of the two is if their mean is plainly slower ([`REJECT`]: on a quiet
//! machine, one thread against the pool; a round of 10^6 atoms spans several time
//! slices, so such a probe is one round). A probe mean under [`SWITCH`] times the chosen mode's
//! switches modes and the wait starts again at [`FIRST_GAP_S`]; otherwise the wait doubles, up to
//! [`LAST_GAP_S`], and is at least [`COST_FACTOR`] times what the probe lost, so that on a steady
//! machine the probes cost about 1% at most, long rounds included (without this rule a probe of
//! rounds of several time slices each would recur after every doubling). Either way both
//! means start again. Rounds that rebuilt the neighbour list (a few times the cost of the
//! others) are not timed.

/// Seconds of timed rounds in the chosen mode before the first probe, and after a switch.
pub const FIRST_GAP_S: f64 = 0.02;
/// The longest wait between probes that doubling reaches, in seconds of timed rounds.
pub const LAST_GAP_S: f64 = 3.2;
/// After a probe that did not switch, the wait is also at least this many times the time the
/// probe lost (so that probes of long rounds cost at most 2%: a probe that lost `t` seconds is
/// followed by at least `50 t` seconds of rounds in the chosen mode), up to [`MAX_GAP_S`].
pub const COST_FACTOR: f64 = 50.0;
/// The longest wait between probes.
pub const MAX_GAP_S: f64 = 30.0;
/// Seconds a probe times.
pub const PROBE_S: f64 = 0.01;
/// Rounds a probe times, and a window of the chosen mode holds, at the least.
pub const MIN_ROUNDS: u32 = 4;
/// A probe switches modes if its mean is below this fraction of the chosen mode's.
pub const SWITCH: f64 = 0.9;
/// A probe ends early, after [`MIN_ROUNDS`], if its mean is above this multiple of the chosen
/// mode's (on a quiet machine one thread is plainly slower: its probes cost a few rounds).
pub const REJECT: f64 = 1.25;

/// Timed rounds: their count and total seconds.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    n: u32,
    secs: f64,
}

impl Window {
    fn add(&mut self, secs: f64) {
        self.n += 1;
        self.secs += secs;
    }
    fn holds(&self, secs: f64) -> bool {
        self.n >= MIN_ROUNDS && self.secs >= secs
    }
    fn mean(&self) -> f64 {
        self.secs / self.n as f64
    }
}

/// The state of the choice between the pool and the calling thread.
#[derive(Debug, Clone)]
pub struct PoolChoice {
    /// Measure and choose; if false every round uses the pool (if there is one).
    on: bool,
    /// The chosen mode: the calling thread alone.
    serial: bool,
    /// The rounds now running probe the other mode; `warm`: its untimed first round is done.
    probing: bool,
    warm: bool,
    /// The chosen mode's rounds since the last probe, and the probe's.
    chosen: Window,
    probe: Window,
    /// Seconds of the chosen mode's rounds to wait for before the next probe.
    gap: f64,
    /// Rounds that ran on the calling thread alone (by choice or probe).
    serial_rounds: u64,
    /// The untimed first round of a probe of the pool ran since the pool was last entered.
    warm_in_entry: bool,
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
            chosen: Window::default(),
            probe: Window::default(),
            gap: FIRST_GAP_S,
            serial_rounds: 0,
            warm_in_entry: false,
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
        if !self.probing && self.chosen.holds(self.gap) {
            // A probe of the pool begins with an untimed round (waking its threads); one of the
            // calling thread alone has nothing to wake.
            (self.probing, self.warm, self.probe) = (true, !self.serial, Window::default());
        }
        let serial = self.serial ^ self.probing;
        self.serial_rounds += serial as u64;
        serial
    }

    /// The round just run (in the mode `next_serial` gave) took `secs`; `rebuilt`: it rebuilt the
    /// neighbour list (then it is not timed).
    pub fn record(&mut self, secs: f64, rebuilt: bool) {
        if !self.on || self.alternate {
            return;
        }
        if self.probing && !self.warm {
            // The untimed first round of a probe, whatever it did.
            self.warm = true;
            self.warm_in_entry = self.serial;
            return;
        }
        if rebuilt || !secs.is_finite() {
            return;
        }
        if !self.probing {
            self.chosen.add(secs);
            return;
        }
        self.probe.add(secs);
        // Plainly slower after MIN_ROUNDS rounds or PROBE_S seconds, whichever comes first (a
        // round of 10^6 atoms spans several time slices on its own); a switch needs both.
        let enough = self.probe.n >= MIN_ROUNDS || self.probe.secs >= PROBE_S;
        let plainly_slower = enough && self.probe.mean() > REJECT * self.chosen.mean();
        if !self.probe.holds(PROBE_S) && !plainly_slower {
            return;
        }
        let (probed, chosen) = (self.probe.mean(), self.chosen.mean());
        if !plainly_slower && probed < SWITCH * chosen {
            self.serial = !self.serial;
            self.gap = FIRST_GAP_S;
        } else {
            // The probe's rounds, the untimed first one of a probe of the pool included, against
            // the chosen mode's.
            let untimed = self.serial as u32;
            let lost = (probed - chosen) * (self.probe.n + untimed) as f64;
            self.gap = (2.0 * self.gap)
                .min(LAST_GAP_S)
                .max(COST_FACTOR * lost)
                .min(MAX_GAP_S);
        }
        (self.probing, self.chosen) = (false, Window::default());
    }

    /// The pool was entered and left for rounds it ran, `secs` more than their own times (waking
    /// its threads, then the caller): a cost of the pool's rounds. It counts in the chosen
    /// mode's window where that is the pool, in a probe's where the pool is probed; not in the
    /// entry that began a probe of the pool (its first round is untimed for the same reason).
    pub fn entered_pool(&mut self, secs: f64) {
        let began_probe = std::mem::take(&mut self.warm_in_entry);
        if !self.on || self.alternate || began_probe || secs.is_nan() || secs <= 0.0 {
            return;
        }
        if !self.serial {
            self.chosen.secs += secs;
        } else if self.probing && self.warm {
            self.probe.secs += secs;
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
    fn run(c: &mut PoolChoice, n: usize, mut t: impl FnMut(bool) -> f64) -> usize {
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
        // Rounds of 1 ms on the pool, 1.8 ms alone. Each probe is four rounds alone (plainly
        // slower: it ends before its 10 ms; a probe of the calling thread has no untimed round)
        // and loses 4 x 0.8 ms: the waits are 20 ms, then 0.16 s (50 times that), 0.32, 0.64,
        // 1.28, 2.56 and 3.2 s of pool rounds.
        let serial = run(&mut c, 20_000, |s| if s { 1.8e-3 } else { 1e-3 });
        assert!(!c.serial);
        assert_eq!(c.gap, LAST_GAP_S);
        // Seven probes by 0.02 + 0.16 + ... + 3.2 s (8.2 s), then one every 3.2 s: ten in 20 s.
        assert_eq!(serial, 10 * 4);
        assert!(
            (serial as f64 * 0.8e-3) / 20.0 < 0.01,
            "probes lose under 1% of the time"
        );
    }

    #[test]
    fn probes_of_long_rounds_are_rare_and_short() {
        // A million atoms: 40 ms a round on the pool, 72 alone. A probe is one round (it spans
        // the probe's 10 ms and is plainly slower); the first comes after four rounds, the next
        // after 40 (50 times the 32 ms it lost), then after 80 (3.2 s).
        let mut c = PoolChoice::new(true);
        let t = |s: bool| if s { 7.2e-2 } else { 4e-2 };
        assert_eq!(run(&mut c, 100, t), 2);
        assert_eq!(run(&mut c, 300, t), 4);
        assert!(!c.serial);
    }

    #[test]
    fn a_busy_machine_moves_the_rounds_to_one_thread_and_a_quiet_one_back() {
        let mut c = PoolChoice::new(true);
        // Quiet: the pool wins.
        run(&mut c, 2000, |s| if s { 2.7e-4 } else { 1.6e-4 });
        assert!(!c.serial);
        // Busy: pool rounds stall by turns (four of 0.27 ms, then four of 0.87: a mean of 0.57),
        // one thread takes 0.41. The first probe after the change switches (the wait is at most
        // 3.2 s of rounds).
        let mut k = 0usize;
        let busy = move |s: bool| {
            k += 1;
            if s {
                4.1e-4
            } else if k % 8 < 4 {
                2.7e-4
            } else {
                8.7e-4
            }
        };
        let before = c.serial_rounds();
        run(&mut c, 20_000, busy);
        assert!(c.serial);
        assert!(c.serial_rounds() - before > 10_000);
        // Quiet again: a probe of the pool switches back.
        run(&mut c, 20_000, |s| if s { 2.7e-4 } else { 1.6e-4 });
        assert!(!c.serial);
    }

    #[test]
    fn rounds_that_rebuild_are_not_timed_nor_the_first_of_a_probe_of_the_pool() {
        // On one thread by choice: after 20 ms of its rounds the pool is probed. Its first
        // round (slow: waking the pool) and a round that rebuilt (ten times slower) are not
        // timed; the probe then needs 10 ms.
        let mut c = PoolChoice {
            serial: true,
            ..PoolChoice::new(true)
        };
        assert_eq!(run(&mut c, 20, |_| 1e-3), 20);
        assert!(!c.next_serial());
        c.record(1.0, false);
        assert!(!c.next_serial());
        c.record(1e-2, true);
        for _ in 0..19 {
            assert!(!c.next_serial());
            c.record(5e-4, false);
            assert!(c.serial);
        }
        assert!(!c.next_serial());
        c.record(5e-4, false);
        assert!(!c.serial, "a probe twice as fast switches");
        assert_eq!(c.gap, FIRST_GAP_S);
        // A probe of the calling thread times its first round, not one that rebuilt.
        assert_eq!(run(&mut c, 20, |_| 1e-3), 0);
        assert!(c.next_serial());
        c.record(1e-2, true);
        assert!(c.next_serial());
        c.record(1.3e-3, false);
        assert_eq!((c.probing, c.probe.n), (true, 1));
    }

    #[test]
    fn entering_the_pool_counts_against_it() {
        // A caller stepping one round at a time: each pool round costs 20 us and entering the
        // pool 70 us more; one thread takes 30 us. Counted, the entries move the rounds to one
        // thread.
        let mut c = PoolChoice::new(true);
        for _ in 0..4000 {
            let s = c.next_serial();
            c.record(if s { 3e-5 } else { 2e-5 }, false);
            if !s {
                c.entered_pool(7e-5);
            }
        }
        assert!(c.serial);
        // Within long steps (one entry for many rounds) the pool stays.
        let mut c = PoolChoice::new(true);
        for k in 0..4000 {
            let s = c.next_serial();
            c.record(if s { 3e-5 } else { 2e-5 }, false);
            if !s && k % 500 == 0 {
                c.entered_pool(7e-5);
            }
        }
        assert!(!c.serial);
    }

    #[test]
    fn off_means_the_pool_for_every_round() {
        let mut c = PoolChoice::new(false);
        assert_eq!(run(&mut c, 500, |s| if s { 1e-5 } else { 1e-3 }), 0);
        assert_eq!(c.serial_rounds(), 0);
    }
}
