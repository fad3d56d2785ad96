//! numpy's default generator, `numpy.random.default_rng(seed)`, for the draws of the fluid
//! workloads: the seed spread by numpy's `SeedSequence` into a PCG64 (XSL-RR output, 128-bit
//! state), uniform draws as `low + (high - low) u` with `u` the top 53 bits of a draw, and normal
//! draws by numpy's 256-layer ziggurat.
//!
//! The uniform draws are numpy's bit for bit. The normal draws follow numpy's ziggurat step for
//! step, but its tables are computed here in f64 from the layer recurrence rather than copied, so
//! a normal draw can differ from numpy's in its last bits (and, in the rare draws that land on a
//! layer's edge, take the other branch).

/// `numpy.random.SeedSequence(seed).generate_state(4, np.uint64)`: the entropy hashed into a pool
/// of four 32-bit words, then four 64-bit words drawn from the pool.
fn seed_sequence(seed: u32) -> [u64; 4] {
    const INIT_A: u32 = 0x43b0_d7e5;
    const MULT_A: u32 = 0x931e_8875;
    const INIT_B: u32 = 0x8b51_f9dd;
    const MULT_B: u32 = 0x58f3_8ded;
    const MIX_MULT_L: u32 = 0xca01_f9dd;
    const MIX_MULT_R: u32 = 0x4973_f715;
    const XSHIFT: u32 = 16;
    let mut hash_const = INIT_A;
    let mut hashmix = |value: u32| {
        let mut v = value ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> XSHIFT)
    };
    let mix = |x: u32, y: u32| {
        let r = x
            .wrapping_mul(MIX_MULT_L)
            .wrapping_sub(y.wrapping_mul(MIX_MULT_R));
        r ^ (r >> XSHIFT)
    };
    let mut pool = [0u32; 4];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(if i == 0 { seed } else { 0 });
    }
    for src in 0..4 {
        for dst in 0..4 {
            if src != dst {
                pool[dst] = mix(pool[dst], hashmix(pool[src]));
            }
        }
    }
    let mut hash_const = INIT_B;
    let mut words = [0u32; 8];
    for (i, w) in words.iter_mut().enumerate() {
        let mut v = pool[i % 4] ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_B);
        v = v.wrapping_mul(hash_const);
        *w = v ^ (v >> XSHIFT);
    }
    [0, 1, 2, 3].map(|k| words[2 * k] as u64 | (words[2 * k + 1] as u64) << 32)
}

const PCG_MULT: u128 = 0x2360_ed05_1fc6_5da4_4385_df64_9fcc_f645;

/// The ziggurat's rightmost layer edge `r` and the area `v` of each of its 256 layers
/// (`r f(r)` plus the tail's, with `f(x) = exp(-x^2 / 2)`).
const ZIGGURAT_R: f64 = 3.654_152_885_361_009;
const ZIGGURAT_V: f64 = 0.004_928_673_233_974_658;

/// The ziggurat's tables, numpy's `ki_double`, `wi_double` and `fi_double`: for layer `i`, the
/// threshold below which a 52-bit draw lies wholly inside the density, the scale from a draw to
/// `x`, and `f` at the layer's edge.
struct Ziggurat {
    ki: [u64; 256],
    wi: [f64; 256],
    fi: [f64; 256],
}

impl Ziggurat {
    fn new() -> Ziggurat {
        let m = (1u64 << 52) as f64;
        let (mut ki, mut wi, mut fi) = ([0u64; 256], [0.0; 256], [0.0; 256]);
        let (mut dn, mut tn) = (ZIGGURAT_R, ZIGGURAT_R);
        let q = ZIGGURAT_V / (-0.5 * dn * dn).exp();
        ki[0] = (dn / q * m) as u64;
        wi[0] = q / m;
        wi[255] = dn / m;
        fi[0] = 1.0;
        fi[255] = (-0.5 * dn * dn).exp();
        for i in (1..255).rev() {
            dn = (-2.0 * (ZIGGURAT_V / dn + (-0.5 * dn * dn).exp()).ln()).sqrt();
            ki[i + 1] = (dn / tn * m) as u64;
            tn = dn;
            fi[i] = (-0.5 * dn * dn).exp();
            wi[i] = dn / m;
        }
        Ziggurat { ki, wi, fi }
    }
}

/// numpy's `Generator(PCG64(SeedSequence(seed)))`.
pub struct Generator {
    state: u128,
    inc: u128,
    ziggurat: Ziggurat,
}

impl Generator {
    /// `numpy.random.default_rng(seed)`.
    pub fn new(seed: u32) -> Generator {
        let s = seed_sequence(seed);
        let (initstate, initseq) = (
            (s[0] as u128) << 64 | s[1] as u128,
            (s[2] as u128) << 64 | s[3] as u128,
        );
        let mut g = Generator {
            state: 0,
            inc: initseq << 1 | 1,
            ziggurat: Ziggurat::new(),
        };
        g.next_u64();
        g.state = g.state.wrapping_add(initstate);
        g.next_u64();
        g
    }

    /// The next 64 bits: the state advanced, then its halves xor-ed and rotated by its top 6 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
        let (hi, lo) = ((self.state >> 64) as u64, self.state as u64);
        (hi ^ lo).rotate_right((hi >> 58) as u32)
    }

    /// A number in [0, 1): the top 53 bits of the next draw.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `Generator.uniform(low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }

    /// `Generator.normal(loc, scale)`: `loc + scale x` with `x` a standard normal draw.
    pub fn normal(&mut self, loc: f64, scale: f64) -> f64 {
        loc + scale * self.standard_normal()
    }

    /// numpy's ziggurat: a layer and a sign from the low 9 bits of a draw, a 52-bit magnitude from
    /// the rest; accepted at once inside the layer's rectangle, else by a second draw against the
    /// density (or, in the bottom layer, from the tail beyond `r`).
    fn standard_normal(&mut self) -> f64 {
        loop {
            let r = self.next_u64();
            let idx = (r & 0xff) as usize;
            let r = r >> 8;
            let rabs = (r >> 1) & 0x000f_ffff_ffff_ffff;
            let mut x = rabs as f64 * self.ziggurat.wi[idx];
            if r & 1 == 1 {
                x = -x;
            }
            if rabs < self.ziggurat.ki[idx] {
                return x;
            }
            if idx == 0 {
                loop {
                    let xx = -(1.0 / ZIGGURAT_R) * (-self.next_f64()).ln_1p();
                    let yy = -(-self.next_f64()).ln_1p();
                    if yy + yy > xx * xx {
                        return if (rabs >> 8) & 1 == 1 {
                            -(ZIGGURAT_R + xx)
                        } else {
                            ZIGGURAT_R + xx
                        };
                    }
                }
            }
            let (f0, f1) = (self.ziggurat.fi[idx - 1], self.ziggurat.fi[idx]);
            if (f0 - f1) * self.next_f64() + f1 < (-0.5 * x * x).exp() {
                return x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seed_gives_numpys_state() {
        // `numpy.random.SeedSequence(42).generate_state(4, np.uint64)` and the PCG64 state of
        // `numpy.random.default_rng(42)`.
        assert_eq!(
            seed_sequence(42),
            [
                11465652750463011511,
                15382171918060459190,
                9018504550953525431,
                3703499796004394495
            ]
        );
        let g = Generator::new(42);
        assert_eq!(g.state, 0xcea4_4f67_9879_8f2a_acbc_7c9d_6886_0ac8);
        assert_eq!(g.inc, 0xfa50_5436_c9a8_416e_66ca_f2e2_8d25_abff);
    }
}
